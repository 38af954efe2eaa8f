# @package _global_
# run with: upp-train experiment=paper   (a GPU run: ResNet34 at 320x240, DiT 8 x 512, batch 32, 300k steps)
# Collect its data first: upp-collect collect=paper (200 displacement / 200 grouping / 150 singulation).
defaults:
  - override /data: lerobot
  - override /model/encoder: resnet34
  - override /model/denoiser: dit_paper
  - override /model/objective: flow_matching
  - override /model/conditioning: prompt
  - override /trainer: gpu
  - override /callbacks: rollout
  - override /eval/suite@rollout_suite: table1

task_name: paper
shape:
  image_height: 240
  image_width: 320
data:
  root: ${paths.data_dir}/paper
  batch_size: 32
  num_workers: 8
model:
  cfg_scale: 5.0
trainer:
  max_steps: 300000
  log_every_n_steps: 50
callbacks:
  rollout:
    every_n_epochs: 20
    n_envs: 8
