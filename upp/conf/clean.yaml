# Root config of `upp-clean` (also `python -m upp.clean`): table cleaning, the paper's fourth experiment.
#   python -m upp.clean                                        # the cleaning suite, shipped cpu_tf2, 50 trials per condition
#   python -m upp.clean suite.trials=5 'suite.only=[oracle_closed,grasp_only]'
#   python -m upp.clean 'suite.only=[vlm_closed]' vlm.base_url=http://localhost:8000/v1 vlm.model=Qwen/Qwen3-VL-8B-Instruct
defaults:
  - _self_
  - paths: default
  - env: default
  - guard: default
  - clean/suite@suite: cleaning
  - hydra: default

task_name: clean
hydra:
  help:
    header: |
      upp-clean: table-cleaning trials (Group with the pushing policy, Grasp with a multi-object Fast
      Graspability), per condition of the suite: JSON + Markdown (completion, objects per grasp, Wilson
      intervals), episode records (resumable) and videos with the plan and prompts drawn.
# The pushing policy Group runs: a .ckpt, an exported .pt, or a shipped policy by name.
policy: cpu_tf2
device: cpu
torch_threads: 1
# Seed of the policy's sampling noise (each Group draws its own stream from it).
noise_seed: 0
# Episodes per condition recorded as mp4 (plan, prompts and grasps drawn).
videos_per_condition: 1
output_dir: ${paths.output_dir}
# How an episode runs (upp.clean.episode.EpisodeConfig); the suite's conditions set loop / grasp_only.
# max_retries: repeats of a failed Group / Grasp in closed loop (chosen on development seeds: docs/cleaning.md).
episode:
  max_primitives: 12
  max_retries: 2
  # Each retry of a failed Group pushes the other object of the pair (measured on development seeds).
  retry_swaps_roles: false
  # A pair one grasp candidate already spans is grasped, not pushed (measured on development seeds).
  ready_by_grasp: false
  group_max_ticks: 200
  grid_res_m: 0.0025
# The VLM planner (upp.clean.vlm.VLMConfig): empty base_url / model / api_key come from
# UPP_VLM_BASE_URL / UPP_VLM_MODEL / UPP_VLM_API_KEY; with no server a `vlm` condition falls back to
# the oracle (and says so in its records).
vlm:
  base_url: ""
  model: ""
  api_key: ""
  timeout_s: 60.0
  max_retries: 2
  point_format: pixel
  structured_output: true
