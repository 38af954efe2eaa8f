# Object poses (observation.environment_state) instead of images: fast CPU runs and an ablation.
_target_: upp.models.lowdim_encoder.LowDimEncoder
hidden_dim: 256
out_dim: 128
