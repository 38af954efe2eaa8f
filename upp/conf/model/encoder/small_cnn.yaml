# A small GroupNorm CNN (random init) shared by both cameras, for CPU runs: four stride-2 stages
# (1/16 resolution, like ResNet's 1/32 at twice the input size), ~0.1M parameters.
_target_: upp.models.image_encoder.CameraEncoder
num_keypoints: 16
backbone:
  _target_: upp.models.backbones.SmallCNN
  channels: [16, 32, 64, 128]
  convs_per_stage: 1
  groups: 8
