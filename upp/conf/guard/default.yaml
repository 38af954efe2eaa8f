# The motion guard between every policy and every consumer: upp.runtime.guard.GuardConfig
# (structured config guard/schema) with its defaults, the reference rig's teleoperation box, a 5 cm /
# 0.5 rad per-tick step limit (looser than the simulator's 2 cm / 0.2 rad tracking: in normal
# operation it changes nothing) and NaN rejection. Override e.g. guard.max_step_m=0.03.
defaults:
  - schema
  - _self_
