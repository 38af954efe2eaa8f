model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "step_{step:07d}"
  auto_insert_metric_name: false
  monitor: ${monitor}
  mode: min
  save_top_k: 1
  save_last: true
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
progress_log:
  _target_: upp.progress.ProgressLog
  every_n_steps: 100
