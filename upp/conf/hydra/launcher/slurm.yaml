# SLURM cluster multirun: `upp-train -m hydra/launcher=slurm ...` (needs `pip install -e ".[cluster]"`).
defaults:
  - submitit_slurm
timeout_min: 1440
gpus_per_node: 1
tasks_per_node: 1
cpus_per_task: 8
mem_gb: 64
nodes: 1
