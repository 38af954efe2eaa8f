# The OM-Y layout of the authors' recordings (ROBOTIS OpenManipulator-Y, LeRobot v3, 15 fps):
#   upp-train experiment=... data=lerobot data/features=omy data.root=/path/to/recording
# cam_scene1 looks at the table (the prompt's image), cam_wrist rides on the gripper; cam_scene2 is
# a second scene view that upp's models do not read: it is reported as ignored.
# The recordings' state and action are joint space (+ gripper): `upp-data check --for ...` refuses
# them; `upp-data convert-joints SRC --out DST` writes their EE poses (OM-Y forward kinematics).
# 15 fps is resampled to the 10 Hz control rate (upp.data.resample).
defaults:
  - upp
  - _self_

cameras:
  table: observation.images.cam_scene1
  wrist: observation.images.cam_wrist
env_state: null
# Free-text task strings of the recordings -> skills.
tasks:
  "(?=.*\\b(group|gather|together|next to|beside)\\b).*": grouping
  "(?=.*\\b(singulat|separat|isolat|apart|away from)).*": singulation
  "(?=.*\\b(push|move|displace)\\b).*": displacement
