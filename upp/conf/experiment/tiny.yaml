# @package _global_
# run with: upp-train experiment=tiny   (a few seconds on CPU: tests and first contact)
defaults:
  - override /model/encoder: small_cnn
  - override /model/denoiser: dit_tiny
  - override /trainer: cpu

task_name: tiny
shape:
  image_height: 48
  image_width: 64
model:
  encoder:
    num_keypoints: 8
    backbone:
      channels: [8, 16]
      groups: 4
  obs_encoder:
    num_layers: 1
data:
  batch_size: 8
trainer:
  max_steps: 20
  log_every_n_steps: 5
  num_sanity_val_steps: 0
optim:
  scheduler:
    warmup_steps: 5
