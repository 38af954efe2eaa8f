# The simulated OM-Y (upp.robot.sim_server): a rosbridge server started in this process whose robot is
# the MuJoCo arm (upp.arm.sim.ArmSim) on a scene of the simulator's presets; the policy reaches it
# through the same roslibpy client and topics as the real arm (robot=omy's keys, url set on start).
# Run it on its own with `python -m upp.robot.sim_server` and deploy with robot=omy robot.url=....
defaults:
  - omy
  - _self_
kind: sim
# base_pos_m: the simulated arm's own (below the table top), read from the simulator on start.
robot_type: omy_sim
object_poses_topic: /upp/object_poses
server:
  host: 127.0.0.1
  port: 0                 # 0: any free port
  scene: table1/displacement
  seed: 0
  joint_hz: 50.0
  camera_hz: 15.0
  image_width_px: 320
  image_height_px: 240
  jpeg_quality: 90
  stop_on_success: true
