# Paper Table II clutter (3 and 5 objects; two clusters of 3), eval seeds.
defaults:
  - default
  - _self_
scene: table2/mixed
scene_split: eval
