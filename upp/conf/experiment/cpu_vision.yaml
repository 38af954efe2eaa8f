# @package _global_
# run with: upp-train experiment=cpu_vision data.root=outputs/datasets/small
# The camera-only CPU preset (the paper's inputs): at run time the policy reads only the table and
# wrist images, the EE pose and the prompt, never the simulator's object poses
# (tests/test_cpu_vision_preset.py checks its keys). Both cameras go through one small GroupNorm CNN
# with spatial-softmax keypoints at 96 x 128, with the prompt-aware random crop; the rest is the
# cpu preset. Its figures (not yet at the issue's targets) are in docs/results.md.
defaults:
  - cpu
  - override /model/encoder: small_cnn

task_name: cpu_vision
model:
  # Random 90 % crops in training (the prompt pixels move with the image), centred in evaluation.
  crop_ratio: 0.9
  encoder:
    num_keypoints: 32
