# Quick start: the paper's scene distributions, a tenth of its episodes.
name: small
episodes:
  displacement: 20
  grouping: 20
  singulation: 15
scenes:
  displacement: train/displacement
  grouping: train/grouping
  singulation: train/singulation
