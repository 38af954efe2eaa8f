# The real OM-Y through rosbridge (upp.robot.omy.OmyConfig): start rosbridge on the robot's machine
# (`ros2 launch rosbridge_server rosbridge_websocket_launch.xml`) and give its URL. Names as in the
# authors' launch files; object_poses_topic: a geometry_msgs/PoseArray from an object tracker, needed
# only by policies that read object poses (the cpu preset's), null otherwise.
kind: omy
# The arm base (link0) in the policy's world frame (world = robot base on the rig: the origin).
base_pos_m: [0.0, 0.0, 0.0]
robot_type: omy
url: ws://localhost:9090
joint_names: [joint1, joint2, joint3, joint4, joint5, joint6, rh_r1_joint]
joint_states_topic: /joint_states
trajectory_topic: /arm_controller/joint_trajectory
camera_topic: /camera/{name}/color/image_raw/compressed
table_camera: camera_scene1
wrist_camera: camera_wrist
object_poses_topic: null
point_time_s: 0.1
command_gripper: false
connect_timeout_s: 10.0
reconnect_max_delay_s: 2.0
