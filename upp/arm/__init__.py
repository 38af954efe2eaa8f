"""The ROBOTIS OpenManipulator-Y in upp: kinematics, IK, the arm in MuJoCo and the arm env.

- ``upp.arm.kinematics``: joint names, limits, forward kinematics, the tool-down rotation, frames.
- ``upp.arm.ik``: damped-least-squares IK (joint limits, per-tick step limit, failure flag).
- ``upp.arm.config``: ``ArmConfig`` and ``ArmEnvConfig`` (Hydra ``env=arm``).
- ``upp.arm.model``: the arm's MJCF from primitives.
- ``upp.arm.env``: ``ArmPushEnv``, PushEnv's interface driven through the arm.
- ``upp.arm.sim``: ``ArmSim``, the same at the joint level (for a simulated robot server).

Reference: docs/arm.md. ``kinematics`` and ``ik`` import neither MuJoCo nor gymnasium.
"""
