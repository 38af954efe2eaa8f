# Root config of `upp-deploy`: a policy on a robot through the safety layer, recorded as a LeRobot v3 dataset.
#   upp-deploy checkpoint=cpu_x3 robot=sim prompt.task=displacement prompt.u1=[150,140] prompt.u2=[200,120]
#   upp-deploy checkpoint=run/last.ckpt robot=omy robot.url=ws://192.168.0.10:9090 prompt.task=... safety.dry_run=true
# Ctrl-C / SIGTERM: the arm holds, the episode so far is saved. docs/robot.md has the details.
defaults:
  - paths: default
  - guard: default
  - robot: sim
  - hydra: default
  - _self_

task_name: deploy
# A .ckpt from upp-train, a .pt from upp-export, or a shipped policy's name (cpu_x3, cpu_x3.pt).
checkpoint: ???
# The prompt: the task and two pixels on the table image (u1: the object; u2: the goal point, the
# target object, or the push direction's end). image_size: (width, height) of the image the pixels
# were clicked on; null: the recorded table image (record.image_width_px x record.image_height_px).
prompt:
  task: ???
  u1: ???
  u2: ???
  image_size: null
control_hz: 10
max_ticks: 300
# Pushing is planar: every command rides at the pushing height, as PushEnv enforces it (its
# EnvConfig.ee_height_m); null: the policy's own z (still clipped to guard.z_m).
push_height_m: 0.008
# The pose limits per tick: PushEnv's tracking limits, under which the policies were trained (its
# EnvConfig.max_step_m / max_yaw_step_rad); a robot's joint controller follows whatever it is sent.
guard:
  max_step_m: 0.02
  max_yaw_step_rad: 0.2
# The safety layer (upp.robot.safety.SafetyConfig); the pose limits are the guard group's.
safety:
  max_joint_step_rad: 0.6
  max_image_age_s: 0.5
  max_joint_age_s: 0.25
  max_object_age_s: 0.5
  max_hold_s: 10.0
  dry_run: false
# Recorded camera frames (height x width); the dataset (episodes append) and the run's summary.
record:
  image_height_px: 240
  image_width_px: 320
name: deploy
dataset_dir: ${paths.data_dir}/${name}
run_dir: ${paths.output_dir}
video:
  _target_: upp.data.video.VideoOptions
  codec: libsvtav1
  crf: 30
  gop: 2
device: cpu
torch_threads: 1
use_ema: true
# Seed of the policy's sampling noise (null: torch's global stream, unseeded).
noise_seed: 0
progress: true
progress_every: 10
