"""The OM-Y in a pushing scene's MJCF: links from primitives, position actuators, the gripper at the flange.

Written from the published kinematics (``upp.arm.kinematics``), not from ROBOTIS's model files:
each link is one or two capsules between its joint origins (collision and look), masses rounded
from the published link masses, inertias from the capsules. The gripper is PushEnv's
(``upp.sim.scene.gripper_geoms``: finger pads, palm, wrist, wrist camera) on a body fixed to
``link6`` at ``end_effector_link`` (link6 + (0, -0.244, 0)), turned into upp's EE frame
(``R0.T``), so the wrist camera sits on link6 at the rig's offset: (0, -0.094, 0.07) m in
link6's axes, looking along the tool. ``rh_r1_joint`` is a hinge in the gripper driven by its own
position actuator; the pads stay at ``EnvConfig.gripper.finger_gap_m`` (see ``ArmConfig``).

Contacts: the arm's bodies touch the objects, never each other, the table or the base (the rig
keeps the arm above the table; PushEnv's gripper does not touch the table either).
"""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from upp.arm.config import ArmConfig, ArmEnvConfig
from upp.arm.kinematics import (
    ARM_JOINTS,
    EE_OFFSET_M,
    EFFORT_LIMIT_NM,
    GRIPPER_JOINT,
    GRIPPER_RANGE_RAD,
    JOINT_AXES,
    JOINT_LOWER_RAD,
    JOINT_OFFSETS_M,
    JOINT_UPPER_RAD,
    R0,
)
from upp.sim.config import EnvConfig
from upp.sim.scene import GRIPPER_BODY, SceneHandles, build_model, fmt, gripper_geoms
from upp.sim.spec import SceneSpec

LINKS: tuple[str, ...] = ("link1", "link2", "link3", "link4", "link5", "link6")
BASE_BODY = "link0"
GRIPPER_DRIVE_BODY = "gripper_drive"
ARM_RGBA = "0.86 0.86 0.88 1"
JOINT_RGBA = "0.25 0.25 0.28 1"
LINK_MASS_KG = (2.06, 3.68, 2.39, 1.40, 1.40, 0.65)
"""Published link masses (rounded); inertias follow from the capsules."""
LINK_CAPSULES: tuple[tuple[tuple[tuple[float, ...], tuple[float, ...], float], ...], ...] = (
    (((0, 0, -0.03), (0, 0, 0.03), 0.055), ((0, 0, 0), (0, -0.10, 0), 0.05)),
    (((0, 0, 0), (0, 0, 0.247), 0.045),),
    (((0, 0, 0), (0, 0, 0.2195), 0.04), ((0, 0, 0.2195), (0, 0.10, 0.2195), 0.035)),
    (((0, 0, 0), (0, -0.113, 0), 0.035),),
    (((0, 0, 0), (0, 0, 0.1155), 0.035),),
    (((0, 0, 0), (0, -0.09, 0), 0.035),),
)
"""Per link: capsules (from (3,), to (3,), radius) in the link's frame, m."""
PEDESTAL_HEIGHT_M = 0.14
"""The base unit (a cylinder up to below joint1's housing)."""
GRIPPER_ACTUATOR = (50.0, 3.5)
"""``rh_r1_joint``'s position actuator: kp (N m / rad), force limit (N m), as the rig's DX servo."""


def _quat_of(rot: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rot, dtype=np.float64).reshape(9))
    return quat


def _link(parent: ET.Element, i: int, arm_cfg: ArmConfig) -> ET.Element:
    body = ET.SubElement(parent, "body", name=LINKS[i], pos=fmt(JOINT_OFFSETS_M[i]), gravcomp="1")
    ET.SubElement(
        body,
        "joint",
        name=ARM_JOINTS[i],
        type="hinge",
        axis=fmt(JOINT_AXES[i]),
        range=fmt([JOINT_LOWER_RAD[i], JOINT_UPPER_RAD[i]]),
        armature=fmt(arm_cfg.armature_kgm2),
        frictionloss=fmt(arm_cfg.frictionloss_nm),
    )
    capsules = LINK_CAPSULES[i]
    for k, (a, b, r) in enumerate(capsules):
        ET.SubElement(
            body,
            "geom",
            name=f"{LINKS[i]}_{k}",
            type="capsule",
            fromto=fmt([*a, *b]),
            size=fmt(r),
            mass=fmt(LINK_MASS_KG[i] / len(capsules)),
            rgba=ARM_RGBA if k == 0 or i != 0 else JOINT_RGBA,
        )
    return body


def arm_effector(root: ET.Element, world: ET.Element, cfg: EnvConfig, scene: SceneSpec) -> None:
    """``upp.sim.scene.EffectorBuilder`` of the OM-Y: base, six links, the gripper, actuators, contacts."""
    if not isinstance(cfg, ArmEnvConfig):
        raise ValueError(f"the arm needs an ArmEnvConfig, got {type(cfg).__name__}")
    arm = cfg.arm
    base = ET.SubElement(world, "body", name=BASE_BODY, pos=fmt(arm.base_pos_m))
    ET.SubElement(
        base,
        "geom",
        name="pedestal",
        type="cylinder",
        fromto=fmt([0, 0, 0, 0, 0, PEDESTAL_HEIGHT_M]),
        size="0.06",
        rgba=ARM_RGBA,
    )
    parent = base
    for i in range(len(LINKS)):
        parent = _link(parent, i, arm)
    gripper = ET.SubElement(
        parent, "body", name=GRIPPER_BODY, pos=fmt(EE_OFFSET_M), quat=fmt(_quat_of(R0.T)), gravcomp="1"
    )
    gripper_geoms(gripper, cfg)
    palm_top = cfg.gripper.finger_length_m + cfg.gripper.palm_size_m[2]
    drive = ET.SubElement(gripper, "body", name=GRIPPER_DRIVE_BODY, pos=fmt([0, 0, palm_top]), gravcomp="1")
    ET.SubElement(
        drive,
        "joint",
        name=GRIPPER_JOINT,
        type="hinge",
        axis="1 0 0",
        range=fmt(GRIPPER_RANGE_RAD),
        damping="1",
        armature="0.01",
    )
    ET.SubElement(
        drive,
        "geom",
        name="gripper_drive",
        type="box",
        size="0.01 0.03 0.004",
        pos="0 0 0.004",
        contype="0",
        conaffinity="0",
        mass="0.05",
        rgba=JOINT_RGBA,
    )
    actuator = ET.SubElement(root, "actuator")
    for i, joint in enumerate(ARM_JOINTS):
        ET.SubElement(
            actuator,
            "position",
            name=joint,
            joint=joint,
            kp=fmt(arm.kp_nm_per_rad),
            dampratio=fmt(arm.dampratio),
            ctrlrange=fmt([JOINT_LOWER_RAD[i], JOINT_UPPER_RAD[i]]),
            forcerange=fmt([-EFFORT_LIMIT_NM[i], EFFORT_LIMIT_NM[i]]),
        )
    kp, force = GRIPPER_ACTUATOR
    ET.SubElement(
        actuator,
        "position",
        name=GRIPPER_JOINT,
        joint=GRIPPER_JOINT,
        kp=fmt(kp),
        dampratio="1",
        ctrlrange=fmt(GRIPPER_RANGE_RAD),
        forcerange=fmt([-force, force]),
    )
    contact = ET.SubElement(root, "contact")
    bodies = ["world", BASE_BODY, *LINKS, GRIPPER_BODY, GRIPPER_DRIVE_BODY]
    for a, b in itertools.combinations(bodies, 2):
        if {a, b} != {"world", BASE_BODY}:
            ET.SubElement(contact, "exclude", body1=a, body2=b)


@dataclass(frozen=True)
class ArmHandles:
    """The arm's addresses in a compiled model, resolved once: qpos / dof address and actuator id of
    each of the 7 joints (``upp.arm.kinematics.JOINT_NAMES`` order), and each servo's velocity
    lead ``kv / kp`` (s): a target ``q_ref + lead * qd_ref`` gives the force
    ``kp (q_ref - q) + kv (qd_ref - qd)``, a servo with velocity feed-forward (as a trajectory
    controller sends), which follows a moving target without the lag of a damped servo."""

    qpos: np.ndarray  # (7,) int
    dof: np.ndarray  # (7,) int
    actuator: np.ndarray  # (7,) int
    lead_s: np.ndarray  # (7,) float, kv / kp

    @classmethod
    def resolve(cls, model: mujoco.MjModel) -> ArmHandles:
        names = (*ARM_JOINTS, GRIPPER_JOINT)
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        acts = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names]
        missing = [n for n, j, a in zip(names, joints, acts, strict=True) if j < 0 or a < 0]
        if missing:
            raise ValueError(f"the model lacks the arm joints or actuators {missing}")
        return cls(
            qpos=np.array([model.jnt_qposadr[j] for j in joints], dtype=np.int64),
            dof=np.array([model.jnt_dofadr[j] for j in joints], dtype=np.int64),
            actuator=np.array(acts, dtype=np.int64),
            lead_s=-model.actuator_biasprm[acts, 2] / model.actuator_gainprm[acts, 0],
        )


def build_arm_model(scene: SceneSpec, cfg: ArmEnvConfig) -> tuple[mujoco.MjModel, SceneHandles, ArmHandles]:
    """Compile ``scene`` with the OM-Y and resolve the scene's and the arm's named parts."""
    model, handles = build_model(scene, cfg, arm_effector)
    return model, handles, ArmHandles.resolve(model)
