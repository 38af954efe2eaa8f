# Run directories under outputs/: one per run, one per multirun job.
run:
  dir: ${paths.outputs_dir}/runs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.outputs_dir}/multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}_${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      exclude_keys: [seed, ckpt_path, trainer.max_steps]
job_logging:
  handlers:
    file:
      filename: ${hydra.runtime.output_dir}/${task_name}.log
