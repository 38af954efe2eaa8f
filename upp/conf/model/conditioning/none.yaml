# Unconditional (no goal); guidance does not apply (cfg_scale is ignored).
_target_: upp.models.conditioning.NoConditioner
_partial_: true
dropout_prob: 0.0
