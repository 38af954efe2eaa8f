# The scripted experts' tunable behaviour: upp.sim.experts.ExpertConfig (structured config
# expert/schema) with its defaults, ~10 cm/s operator-like motion, varied contacts and paths.
# Top-level keys are the shared push machine's (expert.max_speed_m_s=0.08); each other concern is
# a nested config (upp/sim/experts/config.py): expert.contact, expert.edge_guard, expert.route,
# expert.displacement, expert.singulation and expert.grouping with its ways in
# (expert.grouping.approach) and repositioning pushes (expert.grouping.reposition), e.g.
#   expert.grouping.turn_enter_rad=0.5 expert.grouping.approach.gap_m=0.006
# A non-positive value (where the field does not allow 0) is refused naming its key. A dataset
# records the values it was collected with; a resumed collection must use the same ones.
defaults:
  - schema
  - _self_
