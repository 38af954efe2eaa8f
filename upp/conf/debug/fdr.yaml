# @package _global_
# run with: upp-train debug=fdr   (one train + one val batch, no logger side effects)
trainer:
  fast_dev_run: true
  enable_progress_bar: false
logger: null
callbacks: null
