# Local parallel multirun: `upp-train -m hydra/launcher=local ...` (joblib, one process per job).
defaults:
  - joblib
n_jobs: 2
