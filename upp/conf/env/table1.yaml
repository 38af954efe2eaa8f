# Paper Table I scenes (1 object / 2 objects / a cluster of 3), eval seeds.
defaults:
  - default
  - _self_
scene: table1/mixed
scene_split: eval
