# Where things go. Everything a run writes lives under outputs/ (git-ignored).
root_dir: ${hydra:runtime.cwd}
outputs_dir: ${paths.root_dir}/outputs
data_dir: ${paths.outputs_dir}/datasets
output_dir: ${hydra:runtime.output_dir}
