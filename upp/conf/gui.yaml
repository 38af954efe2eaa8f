# Root config of `upp-gui` (also `python -m upp.gui`): the prompt page. Pick the task, click u1 and
# u2 on the table-camera image in a browser, watch the policy push (upp/gui, docs/gui.md).
#   upp-gui open_browser=true                   # shipped policy cpu_x5_ft, scene table1/grouping: http://127.0.0.1:8765/
#   upp-gui policy=<run>/checkpoints/last.ckpt preset=table2/grouping_5 seed=3 port=8080
#   upp-gui host=0.0.0.0                        # reachable from other machines (anyone who reaches it can drive the sim)
defaults:
  - _self_
  - paths: default
  - env: default
  - guard: default
  - hydra: default

task_name: gui
host: 127.0.0.1
# 0: any free port (the line "upp-gui: serving on URL" says which).
port: 8765
# Open the page in this machine's web browser once it is served.
open_browser: false
# A .ckpt, an exported .pt, or a shipped policy by name (`python -m upp.weights` lists them); the page
# can load another. Prompt-conditioned policies only.
policy: cpu_x5_ft
# The scene the page opens on: a preset of upp.sim.scenes and a seed of upp-eval's evaluation stream.
preset: table1/grouping
seed: 0
task: grouping
# Height of the images on the page (px); the simulator renders the policy's own image size for the
# policy and the display size for the page (the same view), clicks are converted between the two.
display_height_px: 480
# Run defaults the page starts with (null: as the policy was trained / the env's time bound).
run:
  cfg_scale: null
  t_exec: null
  max_steps: null
  # Multiple of real time (1: the control rate, 10 Hz); 0 runs as fast as the machine goes.
  speed: 1.0
# Seed of the sampler noise, per scene as upp-eval's (upp.eval.rollout.episode_noise_seed).
noise_seed: 0
device: cpu
torch_threads: 1
jpeg_quality: 90
# Episodes (video, zipped LeRobot-v3 dataset) go to <output_dir>/episodes/<run>/.
output_dir: ${paths.output_dir}
