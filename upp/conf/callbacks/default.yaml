model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "step_{step:07d}"
  auto_insert_metric_name: false
  monitor: ${monitor}
  mode: min
  save_top_k: 1
  # Lightning >= 2.6 updates `last.ckpt` of a monitored checkpoint only when the monitor improves,
  # so the latest weights get their own callback below (and upp.train saves them at the end).
  save_last: false
last_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  enable_version_counter: false
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
progress_log:
  _target_: upp.progress.ProgressLog
  every_n_steps: 100
