# The scripted experts' tunable behaviour: upp.sim.experts.ExpertConfig (structured config
# expert/schema) with its defaults, ~10 cm/s operator-like motion, varied contacts and paths.
# Override e.g. expert.max_speed_m_s=0.08 (a dataset records the values it was collected with).
defaults:
  - schema
  - _self_
