# A LeRobot v3.0 dataset on disk (written by `upp-collect` or by LeRobot's own recording tools).
# Frames are decoded once into a memory-mapped cache at the training resolution (under cache_root).
# Single-task baselines: data.tasks=displacement (or a list: data.tasks=[grouping,singulation]).
defaults:
  # Which dataset keys feed upp's inputs (conf/data/features: upp = upp's own layout, omy = the
  # authors' OM-Y recordings); check a dataset against a preset with `upp-data check PATH --for experiment=...`.
  - features: upp
  - _self_

_target_: upp.data.datamodule.PushDataModule
root: ${paths.data_dir}/push
# More datasets trained on together with root (same features), e.g. policy-takeover recovery
# demonstrations (upp-collect takeover.checkpoint=...): data.extra_roots=[/abs/path/paper_takeover].
extra_roots: []
tasks: all
val_fraction: 0.1
batch_size: 32
# Batches are memory copies from the frame cache (no decoding) into new tensors, moved by a plain
# DataLoader (pinned memory with CUDA, persistent workers). At 240x320, batch 32, on 2 loaded cores:
# ~3,300-4,300 samples/s in the training process, ~500-600 through one worker (45 ms of worker CPU
# and 15-19 ms of the training process's per batch: fresh shared memory is paid in page faults on
# both sides); docs/results.md, scripts/bench_data.py.
num_workers: 1
n_obs_steps: ${shape.n_obs_steps}
horizon: ${shape.horizon}
image_height: ${shape.image_height}
image_width: ${shape.image_width}
seed: ${seed}
cache_root: ${paths.outputs_dir}/cache
# Where observation.environment_state comes from: null, the dataset's column (the simulator's
# poses); or a callable, e.g. the poses a block detector sees in the table frames
# (experiment=cpu_detected), so an object-pose policy learns from what it reads camera-only.
env_state_source: null
