# @package _global_
# run with: upp-train experiment=cpu_detected data.root=... data.env_state_source.detector=outputs/detector.pt
# The cpu (object-pose) preset trained on the poses a block detector sees in the table frames
# instead of the simulator's, to be composed with that detector into a camera-only policy
# (scripts/camera_policy.py; the whole recipe: scripts/recipe_cpu_vision.sh). The detections are
# computed once per dataset and cached beside its frames.
defaults:
  - cpu

task_name: cpu_detected
data:
  env_state_source:
    _target_: upp.perception.detections.DetectedEnvState
    detector: ???
    camera: ${env.table_camera}
    point_height_m: ${model.encoder.point_height_m}
