# wandb, offline by default: works with no account and no network (sync later with `wandb sync`).
# Online: logger.wandb.offline=false (needs `wandb login`).
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: upp
  name: null
  save_dir: ${paths.output_dir}
  offline: true
  log_model: false
  tags: ${tags}
  group: ${task_name}
