# Paper Table I scenes: 1 object (displacement), 2 objects (grouping), a cluster of 3 (singulation).
# The paper ran 20 real trials per task; we run 50 simulated ones.
name: table1
episodes_per_setting: 50
settings:
  displacement: table1/displacement
  grouping: table1/grouping
  singulation: table1/singulation
