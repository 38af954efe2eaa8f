# @package _global_
# run with: upp-train debug=overfit   (overfit 4 batches: the loss should fall towards zero)
trainer:
  overfit_batches: 4
  max_steps: 2000
  check_val_every_n_epoch: 50
optim:
  scheduler:
    warmup_steps: 10
