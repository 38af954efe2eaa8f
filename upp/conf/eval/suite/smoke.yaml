# A few Table I episodes: for tests and the rollout callback during short runs.
name: smoke
episodes_per_setting: 2
settings:
  displacement: table1/displacement
  grouping: table1/grouping
  singulation: table1/singulation
