"""Build the MuJoCo model of a pushing scene from named parts: table, objects, gripper, cameras.

Physics and contact choices (MuJoCo's modelling guide, and measurements in
``../shared/notes/mujoco-pushing.md``):

- ``timestep`` 2 ms, ``integrator="implicitfast"``: stable for the stiff weld and contacts at a
  cost close to Euler.
- ``cone="elliptic"`` with ``impratio=10``: elliptic friction cones with a stiffer friction
  constraint than the normal one, as recommended for manipulation; it keeps resting objects from
  creeping and makes sticking contacts stick (pushing is quasi-static here, so the end pose of a
  pushed block barely depends on these choices, per the notes).
- ``condim=3`` everywhere: sliding friction only. A box lying on the table already gets
  multi-point face contacts, which resist rotation; torsional friction would double-count it.
- Friction combines by maximum in MuJoCo, so the table (0.2) and the gripper (0.3 by default) are
  given lower coefficients than any object: an object's own ``friction`` then governs its contacts
  with the table and the gripper.
- Default contact ``solref``/``solimp`` (soft, 20 ms time constant): blocks barely penetrate
  (well under 1 mm) at these masses.
- The gripper's pads sit on a *dynamic* body (gravity-compensated) welded to a mocap target:
  contacts on a mocap body itself penetrate about 5x more because a mocap body yields to nothing.
  The weld's time constant (``GripperConfig.weld_timeconst_s``, 10 ms) keeps the lag about 1 mm.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from upp.camera import CameraConfig, Intrinsics, look_at_rotation
from upp.sim.camera import mujoco_camera_attributes
from upp.sim.config import EnvConfig
from upp.sim.spec import SceneSpec

TABLE_FRICTION = 0.2
TABLE_THICKNESS_M = 0.02
TABLE_RGBA = (0.66, 0.60, 0.52, 1.0)
FLOOR_Z_M = -0.75
SETTLE_CLEARANCE_M = 1e-4
"""Objects start this far above the table so that the first step has no penetration."""

TABLE_CAMERA = "table_camera"
WRIST_CAMERA = "wrist_camera"
EE_SITE = "ee_point"
GRIPPER_BODY = "gripper"
MOCAP_BODY = "ee_target"
FINGER_GEOMS = ("finger_left", "finger_right")


def object_name(i: int) -> str:
    """Body (and geom) name of object ``i``."""
    return f"object_{i}"


def fmt(values: object) -> str:
    """Numbers as an MJCF attribute string (9 significant digits)."""
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(np.asarray(values, dtype=np.float64)))


def camera_element(parent: ET.Element, name: str, cfg: CameraConfig, width_px: int, height_px: int) -> None:
    rot = look_at_rotation(np.array(cfg.pos_m), np.array(cfg.lookat_m), np.array(cfg.up))
    xyaxes = np.concatenate([rot[:, 0], -rot[:, 1]])  # MuJoCo camera: x right, y up
    attrs = {
        k: fmt(v)
        for k, v in mujoco_camera_attributes(Intrinsics.from_config(cfg, width_px, height_px)).items()
    }
    ET.SubElement(parent, "camera", name=name, pos=fmt(cfg.pos_m), xyaxes=fmt(xyaxes), **attrs)


EffectorBuilder = Callable[[ET.Element, ET.Element, EnvConfig, SceneSpec], None]
"""Adds what moves the fingers to a scene's MJCF: ``(root, worldbody, cfg, scene)``. The default
(:func:`floating_gripper`) is PushEnv's mocap-welded gripper; ``upp.arm.model`` puts it on the OM-Y."""


def floating_gripper(root: ET.Element, world: ET.Element, cfg: EnvConfig, scene: SceneSpec) -> None:
    """PushEnv's gripper: a gravity-compensated free body welded to a mocap target at the EE start."""
    start = np.array([*scene.ee_start_xy_m, cfg.ee_height_m])
    quat = fmt([np.cos(scene.ee_start_yaw_rad / 2), 0, 0, np.sin(scene.ee_start_yaw_rad / 2)])
    ET.SubElement(world, "body", name=MOCAP_BODY, mocap="true", pos=fmt(start), quat=quat)
    body = ET.SubElement(world, "body", name=GRIPPER_BODY, pos=fmt(start), quat=quat, gravcomp="1")
    ET.SubElement(body, "freejoint", name="gripper_joint")
    gripper_geoms(body, cfg)
    equality = ET.SubElement(root, "equality")
    ET.SubElement(
        equality,
        "weld",
        body1=GRIPPER_BODY,
        body2=MOCAP_BODY,
        solref=fmt([cfg.gripper.weld_timeconst_s, 1.0]),
    )
    contact = ET.SubElement(root, "contact")
    ET.SubElement(contact, "exclude", body1=GRIPPER_BODY, body2="world")


def gripper_geoms(body: ET.Element, cfg: EnvConfig) -> None:
    """The gripper's parts in ``body`` (whose frame is upp's EE frame: origin at the EE point between
    the fingertips, z up the tool, jaw opening along y): EE site, finger pads, palm, the wrist above
    it (visual), the wrist camera with its housing."""
    g = cfg.gripper
    ET.SubElement(body, "site", name=EE_SITE, size="0.003", rgba="0 1 0 0")
    finger_half = np.array([g.finger_width_m, g.finger_thickness_m, g.finger_length_m]) / 2
    y_off = g.finger_gap_m / 2 + g.finger_thickness_m / 2
    for name, sign in zip(FINGER_GEOMS, (1.0, -1.0), strict=True):
        ET.SubElement(
            body,
            "geom",
            name=name,
            type="box",
            size=fmt(finger_half),
            pos=fmt([0.0, sign * y_off, finger_half[2]]),
            friction=fmt([g.friction, 0.005, 0.0001]),
            rgba=fmt(g.rgba),
            mass=fmt(0.1 * g.mass_kg),
        )
    palm_half = np.array(g.palm_size_m) / 2
    palm_z = g.finger_length_m + palm_half[2]
    ET.SubElement(
        body,
        "geom",
        name="palm",
        type="box",
        size=fmt(palm_half),
        pos=fmt([0.0, 0.0, palm_z]),
        friction=fmt([g.friction, 0.005, 0.0001]),
        rgba=fmt(g.rgba),
        mass=fmt(0.8 * g.mass_kg),
    )
    # The arm's wrist above the palm: visual only, but it occludes the table camera as the real arm does.
    wrist_len = 0.10
    ET.SubElement(
        body,
        "geom",
        name="wrist_link",
        type="cylinder",
        size=fmt([0.035, wrist_len / 2]),
        pos=fmt([0.0, 0.0, palm_z + palm_half[2] + wrist_len / 2]),
        contype="0",
        conaffinity="0",
        rgba="0.85 0.85 0.87 1",
        mass=fmt(1e-3),
    )
    cam = cfg.wrist_camera
    ET.SubElement(
        body,
        "geom",
        name="wrist_camera_housing",
        type="box",
        size="0.012 0.021 0.011",
        pos=fmt([cam.pos_m[0], cam.pos_m[1], cam.pos_m[2] + 0.012]),
        contype="0",
        conaffinity="0",
        rgba="0.2 0.2 0.22 1",
        mass=fmt(1e-3),
    )
    # Bracket from the wrist to the housing, above the lens so that it stays out of the camera's view.
    bracket_x = (0.035, cam.pos_m[0] - 0.012)
    ET.SubElement(
        body,
        "geom",
        name="wrist_camera_bracket",
        type="box",
        size=fmt([max(1e-3, (bracket_x[1] - bracket_x[0]) / 2), 0.008, 0.004]),
        pos=fmt([(bracket_x[0] + bracket_x[1]) / 2, cam.pos_m[1], cam.pos_m[2] + 0.017]),
        contype="0",
        conaffinity="0",
        rgba="0.2 0.2 0.22 1",
        mass=fmt(1e-3),
    )
    camera_element(body, WRIST_CAMERA, cam, cfg.image_width_px, cfg.image_height_px)


def scene_xml(scene: SceneSpec, cfg: EnvConfig, effector: EffectorBuilder = floating_gripper) -> str:
    """MJCF text of ``scene`` under ``cfg`` with the gripper moved by ``effector`` (readable, so a
    scene can be inspected or saved)."""
    root = ET.Element("mujoco", model="upp_push")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(
        root,
        "option",
        timestep=fmt(cfg.physics_dt_s),
        integrator="implicitfast",
        cone="elliptic",
        impratio="10",
    )
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "quality", offsamples="4" if cfg.render.antialias else "0", shadowsize="2048")
    ET.SubElement(visual, "headlight", ambient="0.25 0.25 0.25", diffuse="0.25 0.25 0.25", specular="0 0 0")
    ET.SubElement(
        visual,
        "global",
        offwidth=str(max(640, cfg.image_width_px)),
        offheight=str(max(480, cfg.image_height_px)),
    )
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", condim="3")

    world = ET.SubElement(root, "worldbody")
    ET.SubElement(
        world,
        "light",
        name="top",
        pos="0.6 -0.4 1.5",
        dir="-0.25 0.3 -1",
        directional="true",
        diffuse="0.55 0.55 0.55",
        specular="0.1 0.1 0.1",
    )
    ET.SubElement(
        world,
        "geom",
        name="floor",
        type="plane",
        size="3 3 0.1",
        pos=fmt([0, 0, FLOOR_Z_M]),
        rgba="0.35 0.36 0.38 1",
    )
    tx, ty = cfg.table_x_m, cfg.table_y_m
    ET.SubElement(
        world,
        "geom",
        name="table",
        type="box",
        size=fmt([(tx[1] - tx[0]) / 2, (ty[1] - ty[0]) / 2, TABLE_THICKNESS_M / 2]),
        pos=fmt([(tx[0] + tx[1]) / 2, (ty[0] + ty[1]) / 2, -TABLE_THICKNESS_M / 2]),
        friction=fmt([TABLE_FRICTION, 0.005, 0.0001]),
        rgba=fmt(TABLE_RGBA),
    )
    ET.SubElement(
        world,
        "geom",
        name="robot_base",
        type="cylinder",
        size="0.08 0.025",
        pos="0 0 0.025",
        rgba="0.85 0.85 0.87 1",
    )
    camera_element(world, TABLE_CAMERA, cfg.table_camera, cfg.image_width_px, cfg.image_height_px)
    for i, obj in enumerate(scene.objects):
        body = ET.SubElement(
            world,
            "body",
            name=object_name(i),
            pos=fmt([obj.x_m, obj.y_m, obj.size_m[2] / 2 + SETTLE_CLEARANCE_M]),
            quat=fmt([np.cos(obj.theta_rad / 2), 0, 0, np.sin(obj.theta_rad / 2)]),
        )
        ET.SubElement(body, "freejoint", name=f"{object_name(i)}_joint")
        ET.SubElement(
            body,
            "geom",
            name=object_name(i),
            type="box",
            size=fmt(np.array(obj.size_m) / 2),
            mass=fmt(obj.mass_kg),
            friction=fmt([obj.friction, 0.005, 0.0001]),
            rgba=fmt(obj.rgba),
        )
    effector(root, world, cfg, scene)
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True)
class SceneHandles:
    """Ids and addresses resolved once per model, so no code indexes ``qpos`` by magic numbers."""

    object_body: np.ndarray  # (N,) body ids
    object_geom: np.ndarray  # (N,) geom ids
    object_qpos: np.ndarray  # (N,) qpos address of each free joint (x, y, z, qw, qx, qy, qz)
    object_half_size_m: np.ndarray  # (N, 3)
    gripper_body: int
    gripper_qpos: int | None  # None where the gripper has no free joint (on the arm)
    gripper_qvel: int | None
    mocap: int | None  # None where no mocap target drives the gripper (on the arm)
    ee_site: int
    finger_geoms: tuple[int, int]
    table_camera: int
    wrist_camera: int

    @classmethod
    def resolve(cls, model: mujoco.MjModel, n_objects: int) -> SceneHandles:
        def bid(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

        def gid(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

        def jid(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

        bodies = np.array([bid(object_name(i)) for i in range(n_objects)], dtype=np.int64)
        geoms = np.array([gid(object_name(i)) for i in range(n_objects)], dtype=np.int64)
        qpos = np.array(
            [model.jnt_qposadr[jid(f"{object_name(i)}_joint")] for i in range(n_objects)], dtype=np.int64
        )
        gripper_joint = jid("gripper_joint")
        free = gripper_joint >= 0
        mocap_body = bid(MOCAP_BODY)
        return cls(
            object_body=bodies,
            object_geom=geoms,
            object_qpos=qpos,
            object_half_size_m=model.geom_size[geoms].copy(),
            gripper_body=bid(GRIPPER_BODY),
            gripper_qpos=int(model.jnt_qposadr[gripper_joint]) if free else None,
            gripper_qvel=int(model.jnt_dofadr[gripper_joint]) if free else None,
            mocap=int(model.body_mocapid[mocap_body]) if mocap_body >= 0 else None,
            ee_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, EE_SITE),
            finger_geoms=(gid(FINGER_GEOMS[0]), gid(FINGER_GEOMS[1])),
            table_camera=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, TABLE_CAMERA),
            wrist_camera=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, WRIST_CAMERA),
        )


def build_model(
    scene: SceneSpec, cfg: EnvConfig, effector: EffectorBuilder = floating_gripper
) -> tuple[mujoco.MjModel, SceneHandles]:
    """Compile ``scene`` (its gripper moved by ``effector``) into a model and resolve its named parts."""
    model = mujoco.MjModel.from_xml_string(scene_xml(scene, cfg, effector))
    return model, SceneHandles.resolve(model, scene.n_objects)
