# @package _global_
# run with: upp-train experiment=cpu data.root=outputs/datasets/small  (add 'data.extra_roots=[...]' for takeover rounds)
# The CPU preset: object poses as one flat token per step with their offsets from the EE and from the
# back-projected prompt points (upp.models.object_encoder) + prompt, chunk-relative actions, a
# 4 x 128 DiT, at 96 x 128 images for the rollout videos. Its figures and history: docs/results.md.
defaults:
  - override /data: lerobot
  - override /model/encoder: objects
  - override /model/objective: flow_matching
  - override /model/conditioning: prompt
  - override /trainer: cpu
  - override /callbacks: rollout
  - override /eval/suite@rollout_suite: smoke

task_name: cpu
# One intra-op thread: small model, and the quickstart / other jobs share the two cores.
torch_threads: 1
shape:
  image_height: 96
  image_width: 128
data:
  root: ${paths.data_dir}/small
  batch_size: 64
  num_workers: 0
model:
  # Positions relative to the current EE position: absolute poses let the model copy the current
  # pose, as expert commands sit millimetres from it.
  action_frame: relative
  denoiser:
    hidden_dim: 128
    depth: 4
    num_heads: 4
  obs_encoder:
    num_layers: 1
  # Only used by the goal-image baseline (model/conditioning=goal_image): the goal image goes
  # through this small CNN, since the low-dim encoder reads no images.
  goal_image_encoder:
    _target_: upp.models.image_encoder.ImageEncoder
    num_keypoints: 16
    trunk:
      _target_: upp.models.backbones.SmallCNN
      channels: [16, 32, 64, 128]
      convs_per_stage: 1
      groups: 8
optim:
  optimizer:
    lr: 3.0e-4
  scheduler:
    warmup_steps: 200
trainer:
  # 36k steps (~70 min on one core, the issue's "about an hour"): closed-loop success kept rising
  # with steps while the validation loss did not (docs/results.md). The quickstart trains 6k.
  max_steps: 36000
  log_every_n_steps: 25
  num_sanity_val_steps: 0
callbacks:
  rollout:
    every_n_epochs: 0
    n_envs: 2
