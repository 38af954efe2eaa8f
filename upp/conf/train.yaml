# Root config of `upp-train`. Print the composed config with `upp-train --cfg job`.
# Main ablation (one line):
#   upp-train -m model/objective=flow_matching,diffusion model/conditioning=prompt,goal_image data.tasks=all,displacement
defaults:
  - _self_
  - paths: default
  - data: synthetic
  - env: default
  - eval/suite@rollout_suite: smoke
  - model: default
  - optim: adamw
  - trainer: default
  - logger: wandb
  - callbacks: default
  - hydra: default
  - experiment: null
  - debug: null

task_name: train
tags: []
seed: 0
# Checkpoint to resume from (exact resume: weights, EMA, optimizer, scheduler, step, RNG state).
ckpt_path: null
# Fine-tuning: start from a trained policy's EMA weights and normalization (a .ckpt or a shipped
# name such as cpu_x3_36k); optimizer, schedule and step start afresh. Ignored when ckpt_path resumes.
init_weights: null
# Intra-op CPU threads (null: torch's default). Set 1 when other processes share the cores:
# competing OpenMP threads can slow small models down by orders of magnitude.
torch_threads: null
# Metric that checkpointing and early stopping watch; named once here, interpolated elsewhere.
monitor: val/loss

# Time and image shapes shared by data and model (T_obs=2, T_pred=16, T_exec=8, 320x240; docs/conventions.md).
shape:
  n_obs_steps: 2
  horizon: 16
  n_action_steps: 8
  image_height: 240
  image_width: 320
