"""Networks of the policy: image and low-dimensional encoders, the observation Transformer,
goal conditioners, prompt-aware crop, and the DiT denoiser."""

__all__ = [
    "backbones",
    "conditioning",
    "crop",
    "dit",
    "encoder",
    "image_encoder",
    "lowdim_encoder",
    "object_encoder",
    "obs_encoder",
]
