"""Running a policy on a robot: one protocol, a safety layer, the OM-Y over rosbridge, a simulated OM-Y.

- ``protocol``: :class:`~upp.robot.protocol.RobotBackend` (observe / command / hold / stop / close)
  and the :class:`~upp.robot.protocol.Observation` it returns, every part with its timestamp;
- ``safety``: :class:`~upp.robot.safety.SafetyLayer`, always between the policy and a backend
  (the motion guard's pose limits, joint-step limit, NaN rejection, stale-data watchdog, dry run);
- ``messages``: the ROS message dictionaries (JointState, CompressedImage, JointTrajectory) both
  sides of rosbridge build and parse;
- ``omy``: :class:`~upp.robot.omy.OmyBackend`, the OM-Y through rosbridge with ``roslibpy``;
- ``sim_server``: a rosbridge-v2 websocket server whose robot is the simulated arm;
- ``deploy``: ``upp-deploy`` (``python -m upp.robot.deploy``).
"""

__all__ = ["deploy", "messages", "omy", "protocol", "safety", "sim_server"]
