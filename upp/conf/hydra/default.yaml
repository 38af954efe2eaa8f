# Run directories under outputs/: one per run, one per multirun job.
run:
  dir: ${paths.outputs_dir}/runs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.outputs_dir}/multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  # Group overrides (model/objective=...) would nest directories: upp_slug turns / into . (upp.cli).
  subdir: ${hydra.job.num}_${upp_slug:${hydra.job.override_dirname}}
job:
  chdir: false
  config:
    override_dirname:
      # Paths and display knobs say nothing about the run and would put '/' in directory names.
      exclude_keys: [seed, ckpt_path, trainer.max_steps, data.root, paths.outputs_dir, paths.data_dir,
        trainer.enable_progress_bar, torch_threads]
job_logging:
  handlers:
    file:
      filename: ${hydra.runtime.output_dir}/${task_name}.log
