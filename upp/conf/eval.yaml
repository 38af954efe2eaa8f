# Root config of `upp-eval`: a checkpoint (or an exported TorchScript file) on a rollout suite.
#   upp-eval checkpoint=outputs/runs/train/<run>/checkpoints/last.ckpt eval/suite@suite=table1
#   upp-eval checkpoint=policy.pt eval/suite@suite=table2 prompt_kind=vlm n_envs=2
#   upp-eval checkpoint=cpu_x3                   # a shipped policy (upp/weights/cpu_x3/MODEL_CARD.md)
defaults:
  - _self_
  - paths: default
  - env: default
  - guard: default
  - eval/suite@suite: table1
  - hydra: default

task_name: eval
hydra:
  help:
    header: |
      upp-eval: a policy on a rollout suite (JSON + Markdown with Wilson intervals, episode records, videos).
      checkpoint= takes a .ckpt, an exported .pt, or a shipped policy by name: ${upp_shipped:}
      (NAME loads its checkpoint, NAME.pt its export; `python -m upp.weights` lists their figures).
# A .ckpt written by upp-train, or a .pt written by upp-export, or a shipped policy by name:
# NAME (its checkpoint) or NAME.pt (its export); `python -m upp.weights` lists them (cpu_x3).
# An existing path wins over a name.
checkpoint: ???
# Who clicks the prompt: human (near the visible centroid) or vlm (anywhere on the object).
prompt_kind: human
# Parallel environment processes (gymnasium AsyncVectorEnv).
n_envs: 2
device: cpu
# Intra-op threads of the policy process. 1 on CPU: the env workers share the cores, and OpenMP
# threads competing with them made chunk sampling ~40x slower here (39 ms -> 1.5 s per chunk).
torch_threads: 1
use_ema: true
# Override the policy's guidance scale / solver steps (null: as trained).
cfg_scale: null
num_inference_steps: null
# Actions executed per chunk, T_exec (null: as trained; at most T_pred).
n_action_steps: null
# Chunks drawn per prediction, the one most coherent with the previous chunk kept
# (upp.runtime.controller; null or 1: one draw, as trained).
candidates: null
# Episodes per setting recorded as mp4 (prompt drawn).
videos_per_setting: 1
# Offset into the evaluation seed stream (eval seeds never coincide with training scenes).
seed_offset: 0
# Seed of the policy's sampling noise (torch), set after loading: a checkpoint and its exported
# file evaluate to the same episodes; another value gives another draw of the same policy.
noise_seed: 0
output_dir: ${paths.output_dir}
