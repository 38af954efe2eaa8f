# Root config of `upp-collect`: scripted-expert demonstrations -> a LeRobot v3 dataset.
#   upp-collect                          the `small` preset (quick start, a few minutes)
#   upp-collect collect=paper workers=2  the paper's 200 / 200 / 150 episodes
#   upp-collect collect=paper env.prompt.kind=vlm name=paper_vlm
# Running the same command again resumes the dataset (finished episodes kept, none duplicated).
defaults:
  - _self_
  - paths: default
  - env: default
  - guard: default
  - expert: default
  - collect: small
  - hydra: default

task_name: collect
# Dataset name and folder (absolute: under the launch directory, not Hydra's run folder).
name: ${collect.name}
output_dir: ${paths.data_dir}/${name}
# Worker processes running env + expert (0: in this process); the parent writes the dataset.
workers: 2
# First scene seed of each skill's training seed stream (the "train" split of the scene samplers).
seed_offset: 0
# Give up a skill after max_attempts_factor x its missing episodes (failed episodes are rejected).
max_attempts_factor: 3
progress: true
robot_type: upp_sim_omy

# Policy takeover (DAgger-style recovery demonstrations, upp.collect.takeover): this checkpoint (or
# exported .pt, or a shipped policy's name such as cpu_x3) drives the first min_steps..max_steps control steps of each episode, then the expert
# takes over; only the expert's part is recorded. Collect into its own dataset (name=...), then
# train with data.extra_roots=[<that dataset>].
takeover:
  checkpoint: null
  min_steps: 10
  max_steps: 120
  use_ema: true

video:
  _target_: upp.data.video.VideoOptions
  codec: libsvtav1   # LeRobot's default; h264 is faster to encode
  crf: 30
  gop: 2
