# @package _global_
# run with: upp-train -m experiment=ablation [hydra/launcher=local|slurm]
# The paper's comparison grid on the cpu preset: objective x conditioning x training tasks
# (unified, and single-task for each skill). Guidance scale is an inference-time knob: sweep it
# over the trained checkpoints with `upp-eval -m checkpoint=... cfg_scale=1,3,5` (see README).
defaults:
  - cpu

task_name: ablation
hydra:
  sweeper:
    params:
      model/objective: flow_matching,diffusion
      model/conditioning: prompt,goal_image
      data.tasks: all,displacement,grouping,singulation
