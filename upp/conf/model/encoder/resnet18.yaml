# Lighter: the paper's encoder (resnet34.yaml) with a ResNet18 trunk.
defaults:
  - resnet34
  - _self_

backbone:
  arch: resnet18
