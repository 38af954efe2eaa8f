# Paper: one ImageNet ResNet34 shared by both cameras, spatial-softmax keypoints.
# Weights come only from encoder.backbone.weights_path or the local torch hub cache (never
# downloaded); if absent the trunk is randomly initialised with GroupNorm (weights_required=false)
# and Policy.describe()["weights_source"] says which was used. norm: auto = BatchNorm with the
# ImageNet weights, GroupNorm without; to rebuild a trained policy elsewhere, set it to the
# describe()["backbone_norm"] it was trained with.
_target_: upp.models.image_encoder.CameraEncoder
num_keypoints: 32
backbone:
  _target_: upp.models.backbones.ResNetTrunk
  arch: resnet34
  weights: imagenet
  weights_path: null
  weights_required: false
  norm: auto
