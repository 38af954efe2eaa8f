# Tests and smoke runs: two episodes per skill.
name: tiny
episodes:
  displacement: 2
  grouping: 2
  singulation: 2
scenes:
  displacement: train/displacement
  grouping: train/grouping
  singulation: train/singulation
