defaults:
  - wandb
  - csv
