# @package _global_
# run with: upp-train debug=limit   (a few batches per epoch, a few epochs)
trainer:
  limit_train_batches: 5
  limit_val_batches: 2
  max_steps: 20
  log_every_n_steps: 1
