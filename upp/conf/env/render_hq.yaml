# Shadows and 4x multisampling: prettier videos, about 4x slower rendering.
defaults:
  - default
  - _self_
render:
  shadows: true
  antialias: true
