# PushEnv configuration (upp.sim.config.EnvConfig); the reference rig of docs/conventions.md.
# Build with: PushEnv(hydra.utils.instantiate(cfg.env)). Scene presets: upp.sim.scenes.preset_names().
_target_: upp.sim.config.EnvConfig
image_width_px: 320
image_height_px: 240
table_camera:   # RealSense D435 colour stream on the far table corner, ~38 deg from vertical
  _target_: upp.camera.CameraConfig
  ref_width_px: 640
  ref_height_px: 480
  fx_px: 617.0
  fy_px: 617.0
  cx_px: 325.0
  cy_px: 246.0
  pos_m: [0.50, 0.31, 0.38]
  lookat_m: [0.37, 0.04, 0.0]
  up: [0.0, 0.0, 1.0]
  attach: world
wrist_camera:   # RealSense D405 on the gripper, looking along the tool (EE frame, z up)
  _target_: upp.camera.CameraConfig
  ref_width_px: 640
  ref_height_px: 480
  fx_px: 434.0
  fy_px: 434.0
  cx_px: 320.0
  cy_px: 240.0
  pos_m: [0.07, 0.0, 0.15]
  lookat_m: [0.07, 0.0, 0.0]
  up: [1.0, 0.0, 0.0]
  attach: ee
gripper:        # two box finger pads, close to the RH-P12-RN-A, held at a fixed opening
  _target_: upp.sim.config.GripperConfig
  finger_gap_m: 0.012
  finger_width_m: 0.022
  finger_thickness_m: 0.010
  finger_length_m: 0.060
  palm_size_m: [0.060, 0.090, 0.080]
  mass_kg: 0.5
  friction: 0.3
  weld_timeconst_s: 0.01
thresholds:     # goal predicates (documented in upp.sim.config.GoalThresholds)
  _target_: upp.sim.config.GoalThresholds
  displacement_eps_m: 0.03
  grouping_eps_m: 0.05
  grouping_delta_rad: 0.2617993877991494   # 15 deg
  singulation_r_m: 0.10
  tipped_tilt_rad: 0.3490658503988659      # 20 deg
  lifted_m: 0.01
  table_margin_m: 0.0
render:
  _target_: upp.sim.config.RenderConfig
  shadows: false
  antialias: false
prompt:
  _target_: upp.sim.config.PromptSamplerConfig
  kind: human          # human | vlm
  noise_px: 2.0
  singulation_length_m: 0.10
  min_visible_px: 12
workspace_x_m: [0.15, 0.45]
workspace_y_m: [-0.30, 0.30]
table_x_m: [-0.05, 0.65]
table_y_m: [-0.45, 0.45]
ee_height_m: 0.008
max_step_m: 0.02
max_yaw_step_rad: 0.2
physics_dt_s: 0.002
control_hz: 10.0
time_limit_s: 30.0
terminate_on_success: true
scene: train/mixed
scene_split: train
