# A small GroupNorm CNN (random init) shared by both cameras, for CPU runs.
_target_: upp.models.image_encoder.CameraEncoder
num_keypoints: 16
backbone:
  _target_: upp.models.backbones.SmallCNN
  channels: [32, 64, 128]
  groups: 8
