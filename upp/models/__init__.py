"""Networks of the policy: image and low-dimensional encoders, the observation Transformer,
goal conditioners, prompt-aware crop, and the DiT denoiser."""
