# Object tokens from the table image (camera-only at run time): a frozen block detector
# (upp.models.detector, trained by scripts/train_detector.py on the simulator's poses) in front of
# the `objects` encoder, whose calibration, features and layout it keeps.
defaults:
  - objects

_target_: upp.models.detected_encoder.DetectedObjectEncoder
# The detector's constructor arguments (as written in its weights file).
detector:
  channels: [16, 32, 64]
  decoder_channels: 32
  max_objects: 6
  score_threshold: 0.3
# A local weights file (scripts/train_detector.py). null: random weights, as when a checkpoint that
# carries the detector in its state dict is rebuilt.
detector_weights: null
