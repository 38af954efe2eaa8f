_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
accelerator: auto
devices: 1
max_steps: 300000
max_epochs: -1
# bf16 autocast: trainer.precision=bf16-mixed
precision: 32-true
gradient_clip_val: 1.0
log_every_n_steps: 50
check_val_every_n_epoch: 1
val_check_interval: null
num_sanity_val_steps: 2
deterministic: false
enable_progress_bar: true
