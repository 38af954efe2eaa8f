# upp's own layout (what upp-collect writes): the dataset feature map of upp.data.feature_map.
# Camera roles -> dataset keys; a camera no role names is ignored and reported.
cameras:
  table: observation.images.table
  wrist: observation.images.wrist
state: observation.state
action: action
# Object poses (24-D, 6 x [x_m, y_m, theta_rad, present]); null: the dataset has none.
env_state: observation.environment_state
# Prompt pixels [u1x, u1y, u2x, u2y]; optional for model/conditioning=goal_image or none.
prompt: observation.prompt
# Task string -> skill rules ({regex: skill}, whole string, case-insensitive); skill names map to themselves.
tasks: {}
# Another fps than the 10 Hz control rate: resample to it (true) or refuse (false).
resample: true
