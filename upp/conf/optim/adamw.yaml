# Paper: AdamW, lr 1e-4, weight decay 1e-6, 1000 warm-up steps then cosine decay;
# the image backbone trains at `backbone_lr_scale` x lr.
optimizer:
  _target_: torch.optim.AdamW
  _partial_: true
  lr: 1.0e-4
  betas: [0.95, 0.999]
  weight_decay: 1.0e-6
scheduler:
  _target_: upp.lit.warmup_cosine
  _partial_: true
  warmup_steps: 1000
  min_lr_ratio: 0.0
  # Schedule length; <= 0 (e.g. max_steps=-1 with max_epochs) means "what the trainer will run".
  total_steps: ${trainer.max_steps}
backbone_lr_scale: 0.1
ema:
  enabled: true
  # EMA decay ramps as min(max_decay, (1 + step) / (10 + step)) (diffusion-policy style warm-up).
  max_decay: 0.999
