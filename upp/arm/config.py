"""Configuration of the simulated OM-Y (``ArmConfig``) and of the arm env (``ArmEnvConfig``).

``ArmEnvConfig`` is an ``upp.sim.config.EnvConfig`` with an ``arm`` field: every PushEnv setting
(cameras, workspace, thresholds, time limits, scenes) means the same in the arm env, and Hydra's
``env=arm`` (``conf/env/arm.yaml``) selects it; ``upp.sim.make_env`` builds the env a config names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from upp import validate
from upp.arm.ik import IKConfig
from upp.arm.kinematics import GRIPPER_RANGE_RAD, Q_SIM_HOME, SIM_BASE_POS_M
from upp.sim.config import EnvConfig
from upp.validate import as_float_tuple


@dataclass(frozen=True)
class ArmConfig:
    """The simulated arm: where its base is, how its joints are driven, how IK runs.

    - ``base_pos_m``: the base (``link0``) in the world frame, see ``upp.arm.kinematics.SIM_BASE_POS_M``.
    - ``home_q_rad``: the first IK seed at reset (``Q_SIM_HOME``; the rig's push start pose is the second).
    - ``kp_nm_per_rad`` / ``dampratio``: the joints' position actuators, torques clipped to the motors'
      effort limits (61.4 / 31.7 N m). The rig's joint controller tracks closely at 400 Hz; kp 2000
      with critical damping keeps the EE within a few mm of a 20 cm/s command (docs/arm.md), where
      the ROBOTIS model's kp 80 lags by centimetres. ``armature_kgm2`` and ``frictionloss_nm``: joint
      reflected inertia and friction (as ROBOTIS's model).
    - Gravity is compensated in the links (``gravcomp``), as the robot's servos hold their pose.
    - ``gripper_rad``: the ``rh_r1_joint`` command while pushing (the rig's push pose: 0.499). The
      jaw's pads stay at ``EnvConfig.gripper.finger_gap_m`` (pushing never opens it), so a policy
      meets the same fingers as in PushEnv; the joint itself is simulated and reported.
    - ``ik``: the solver (``upp.arm.ik.IKConfig``); its ``max_joint_step_rad`` is the per-tick limit.
    """

    base_pos_m: tuple[float, float, float] = SIM_BASE_POS_M
    home_q_rad: tuple[float, ...] = tuple(float(v) for v in Q_SIM_HOME)
    kp_nm_per_rad: float = 2000.0
    dampratio: float = 1.0
    armature_kgm2: float = 0.1
    frictionloss_nm: float = 0.1
    gripper_rad: float = 0.499
    ik: IKConfig = field(default_factory=IKConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "base_pos_m", as_float_tuple("arm.base_pos_m", self.base_pos_m, 3))
        object.__setattr__(self, "home_q_rad", as_float_tuple("arm.home_q_rad", self.home_q_rad, 6))
        for name in ("kp_nm_per_rad", "dampratio"):
            validate.number(f"arm.{name}", getattr(self, name), positive=True)
        for name in ("armature_kgm2", "frictionloss_nm"):
            validate.number(f"arm.{name}", getattr(self, name), 0.0)
        lo, hi = GRIPPER_RANGE_RAD
        g = validate.number("arm.gripper_rad", self.gripper_rad, lo)
        if g > hi:
            raise ValueError(f"arm.gripper_rad must be in [{lo}, {hi}] rad, got {self.gripper_rad!r}")
        if not isinstance(self.ik, IKConfig):
            raise ValueError(f"arm.ik must be an upp.arm.ik.IKConfig, got {type(self.ik).__name__}")


@dataclass(frozen=True)
class ArmEnvConfig(EnvConfig):
    """``EnvConfig`` plus the arm (see ``ArmConfig``); built into ``upp.arm.env.ArmPushEnv``."""

    ENV_ENTRY_POINT: ClassVar[str] = "upp.arm.env:ArmPushEnv"

    arm: ArmConfig = field(default_factory=ArmConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.arm, ArmConfig):
            raise ValueError(f"env.arm must be an upp.arm.config.ArmConfig, got {type(self.arm).__name__}")
