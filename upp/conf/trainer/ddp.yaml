# Multi-GPU / multi-node data parallel; on a cluster, combine with hydra/launcher=slurm and num_nodes.
defaults:
  - default
accelerator: gpu
strategy: ddp
devices: -1
num_nodes: 1
sync_batchnorm: false
precision: bf16-mixed
