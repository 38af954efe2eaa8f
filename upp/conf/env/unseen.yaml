# Unseen objects (paper Sec. IV-C): 115 x 34 x 34 mm blocks in the Table I settings, eval seeds.
defaults:
  - default
  - _self_
scene: unseen/mixed
scene_split: eval
