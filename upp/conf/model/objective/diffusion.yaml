# DDPM training (T=100, cosine schedule, epsilon prediction); DDIM or DDPM sampling.
_target_: upp.objectives.diffusion.Diffusion
num_train_steps: 100
beta_schedule: squaredcos_cap_v2
sampler: ddim  # or ddpm
prediction_type: epsilon
clip_sample: true
clip_range: 1.0
default_num_steps: null  # null: 10 for ddim, num_train_steps for ddpm
