# Root config of `upp-export`: a upp-train checkpoint -> one TorchScript file.
#   upp-export checkpoint=outputs/runs/train/<run>/checkpoints/last.ckpt [output=policy.pt]
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: export
# A upp-train .ckpt, or a shipped policy's name (python -m upp.weights lists them).
checkpoint: ???
# Default: the checkpoint's path with the suffix .pt (a shipped name: <name>.pt in the run dir)
output: null
use_ema: true
# Fixed in the exported graph (null: as trained).
cfg_scale: null
num_inference_steps: null
# Max |eager - exported| allowed on a fresh random batch (of another batch size than traced),
# relative to the largest |eager| value of the chunk.
parity_rtol: 1.0e-5
