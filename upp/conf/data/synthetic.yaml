# Synthetic batches with the real keys and shapes: for smoke tests and config checks without a dataset.
_target_: upp.data.synthetic.SyntheticDataModule
n_obs_steps: ${shape.n_obs_steps}
horizon: ${shape.horizon}
image_height: ${shape.image_height}
image_width: ${shape.image_width}
train_size: 64
val_size: 16
batch_size: 8
num_workers: 0
seed: ${seed}
tasks: all
