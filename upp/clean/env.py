"""The table-cleaning scene: PushEnv's table, objects and cameras, a container beside the workspace,
and a parallel-jaw gripper whose jaws are actuated dynamic bodies, so that physics decides a grasp.

The gripper (``../shared/notes/table-cleaning.md``, measured facts):

- The palm body is PushEnv's (dynamic, gravity-compensated, welded to a mocap target); each finger
  is its own dynamic body on a slide joint of the palm (never a child of the mocap body: pads on a
  mocap body slide up through the grip), driven by a position actuator whose force is limited to
  ``grip_force_n``: closing on an object, the actuator saturates and squeezes with that force.
- Stroke 0-109 mm like the ROBOTIS RH-P12-RN (``stroke_m``); pushing holds the pads at PushEnv's
  12 mm gap, so the pushing policy meets the fingers it was trained with.
- Box pads on the fingers' inner faces, colliding only through explicit contact pairs with the
  objects: ``condim 4``, friction ``pad_friction``, stiff ``solref 0.005 1`` (at the default 0.02,
  a firm grip passes through the blocks). The finger boxes keep PushEnv's contact settings, so
  pushing is unchanged.
- Objects are delivered when they end inside the container's volume (:meth:`CleanEnv.delivered`),
  never by a weld or a rule.

The motion primitives (:meth:`CleanEnv.move_to`, :meth:`CleanEnv.set_opening`,
:meth:`CleanEnv.grasp_and_deliver`) drive the mocap target straight, at bounded speeds, and leave
the gripper where ``PushEnv.step`` continues from (the pushing height and gap, :meth:`go_home`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from upp import keys
from upp.prompt import Prompt
from upp.sim.config import EnvConfig
from upp.sim.env import PushEnv
from upp.sim.geometry import wrap_angle
from upp.sim.predicates import ObjectState
from upp.sim.prompts import resolve_prompt
from upp.sim.render import SceneRenderer
from upp.sim.scene import FINGER_GEOMS, GRIPPER_BODY, SceneHandles, fmt, object_name, scene_xml
from upp.sim.spec import SceneSpec, TaskSpec
from upp.validate import as_float_tuple, check_positive

JAW_JOINTS = ("jaw_left", "jaw_right")
PAD_GEOMS = ("pad_left", "pad_right")
FINGER_BODIES = ("finger_left_body", "finger_right_body")
CONTAINER = "container"


@dataclass(frozen=True)
class CleanConfig:
    """The cleaning rig (lengths m, speeds m/s and rad/s, forces N, times s).

    - Jaw: ``stroke_m`` 0-109 mm, ``grip_force_n`` per finger, ``jaw_kp`` (N/m) stiff enough
      that a closing finger saturates; ``pad_friction`` and ``pad_solref`` for the grip.
    - Container: inner size ``container_inner_m`` (x, y), wall height, centre ``container_xy_m``
      beside the workspace (y below its -0.30 m edge), on the table. Releases fill it in slots
      ``release_pitch_m`` apart along y, so that blocks land side by side rather than on one another.
    - Motion: ``travel_z_m`` over the objects, ``carry_z_m`` over the container walls,
      ``grasp_tip_z_m`` the fingertips' height in a grasp; speeds ``speed_m_s`` and ``yaw_speed_rad_s``.
    """

    stroke_m: float = 0.109
    grip_force_n: float = 10.0
    jaw_kp: float = 2000.0
    jaw_damping: float = 20.0
    pad_thickness_m: float = 0.002
    pad_length_m: float = 0.045
    pad_friction: float = 0.9
    pad_solref: tuple[float, float] = (0.005, 1.0)
    container_inner_m: tuple[float, float] = (0.20, 0.12)
    container_wall_m: tuple[float, float] = (0.006, 0.05)
    container_xy_m: tuple[float, float] = (0.30, -0.38)
    travel_z_m: float = 0.08
    carry_z_m: float = 0.13
    release_z_m: float = 0.09
    release_pitch_m: float = 0.035
    grasp_tip_z_m: float = 0.006
    opening_margin_m: float = 0.015
    speed_m_s: float = 0.2
    yaw_speed_rad_s: float = 2.0
    close_time_s: float = 0.5
    settle_time_s: float = 0.4

    def __post_init__(self) -> None:
        for name, n in (
            ("pad_solref", 2),
            ("container_inner_m", 2),
            ("container_wall_m", 2),
            ("container_xy_m", 2),
        ):
            object.__setattr__(self, name, as_float_tuple(f"CleanConfig.{name}", getattr(self, name), n))
        check_positive(
            self,
            "stroke_m",
            "grip_force_n",
            "jaw_kp",
            "jaw_damping",
            "pad_thickness_m",
            "pad_length_m",
            "pad_friction",
            "travel_z_m",
            "carry_z_m",
            "release_z_m",
            "speed_m_s",
            "yaw_speed_rad_s",
        )
        if self.carry_z_m <= self.container_wall_m[1] + 0.05:
            raise ValueError(
                f"CleanConfig.carry_z_m={self.carry_z_m} must clear the container walls "
                f"({self.container_wall_m[1]} m) by 0.05 m, room for a carried block"
            )


def _jaw_xml(root: ET.Element, env: EnvConfig, clean: CleanConfig, n_objects: int) -> None:
    """Replace PushEnv's fixed fingers by two slide-jointed, actuated finger bodies with pads."""
    g = env.gripper
    body = next(b for b in root.iter("body") if b.get("name") == GRIPPER_BODY)
    for geom in [e for e in body.findall("geom") if e.get("name") in FINGER_GEOMS]:
        body.remove(geom)
    fh = np.array([g.finger_width_m, g.finger_thickness_m, g.finger_length_m]) / 2
    pt = clean.pad_thickness_m
    pad_h = np.array([g.finger_width_m / 2, pt / 2, clean.pad_length_m / 2])
    for finger, pad, joint, fbody, sign in zip(
        FINGER_GEOMS, PAD_GEOMS, JAW_JOINTS, FINGER_BODIES, (1.0, -1.0), strict=True
    ):
        fb = ET.SubElement(body, "body", name=fbody, gravcomp="1")
        # qpos = the pad face's distance from the jaw's centre plane: opening = 2 qpos.
        ET.SubElement(
            fb,
            "joint",
            name=joint,
            type="slide",
            axis=fmt([0, sign, 0]),
            range=fmt([0.0, clean.stroke_m / 2]),
            damping=fmt(clean.jaw_damping),
        )
        ET.SubElement(
            fb,
            "geom",
            name=finger,
            type="box",
            size=fmt(fh),
            pos=fmt([0, sign * (pt + fh[1]), fh[2]]),
            friction=fmt([g.friction, 0.005, 0.0001]),
            rgba=fmt(g.rgba),
            mass=fmt(0.1 * g.mass_kg),
        )
        ET.SubElement(
            fb,
            "geom",
            name=pad,
            type="box",
            size=fmt(pad_h),
            pos=fmt([0, sign * pt / 2, pad_h[2]]),
            contype="0",
            conaffinity="0",
            rgba="0.1 0.1 0.1 1",
            mass=fmt(0.005),
        )
    contact = root.find("contact")
    ET.SubElement(contact, "exclude", body1=FINGER_BODIES[0], body2=FINGER_BODIES[1])
    for fbody in FINGER_BODIES:
        ET.SubElement(contact, "exclude", body1=fbody, body2="world")
    mu = clean.pad_friction
    for pad in PAD_GEOMS:
        for i in range(n_objects):
            ET.SubElement(
                contact,
                "pair",
                geom1=pad,
                geom2=object_name(i),
                condim="4",
                friction=fmt([mu, mu, 0.005, 0.0001, 0.0001]),
                solref=fmt(clean.pad_solref),
            )
    actuator = ET.SubElement(root, "actuator")
    f = clean.grip_force_n
    for joint in JAW_JOINTS:
        ET.SubElement(
            actuator,
            "position",
            name=f"{joint}_act",
            joint=joint,
            kp=fmt(clean.jaw_kp),
            ctrlrange=fmt([0.0, clean.stroke_m / 2]),
            forcerange=fmt([-f, f]),
        )


def _container_xml(root: ET.Element, clean: CleanConfig) -> None:
    """A tray of a floor and four walls resting on the table (static, part of the world)."""
    world = root.find("worldbody")
    (ix, iy), (t, h) = clean.container_inner_m, clean.container_wall_m
    cx, cy = clean.container_xy_m
    body = ET.SubElement(world, "body", name=CONTAINER, pos=fmt([cx, cy, 0.0]))
    rgba = "0.25 0.45 0.75 1"
    parts = {
        "floor": ([ix / 2 + t, iy / 2 + t, t / 2], [0, 0, t / 2]),
        "wall_xp": ([t / 2, iy / 2 + t, h / 2], [ix / 2 + t / 2, 0, h / 2]),
        "wall_xn": ([t / 2, iy / 2 + t, h / 2], [-ix / 2 - t / 2, 0, h / 2]),
        "wall_yp": ([ix / 2, t / 2, h / 2], [0, iy / 2 + t / 2, h / 2]),
        "wall_yn": ([ix / 2, t / 2, h / 2], [0, -iy / 2 - t / 2, h / 2]),
    }
    for name, (size, pos) in parts.items():
        ET.SubElement(
            body, "geom", name=f"{CONTAINER}_{name}", type="box", size=fmt(size), pos=fmt(pos), rgba=rgba
        )


def clean_scene_xml(scene: SceneSpec, env: EnvConfig, clean: CleanConfig) -> str:
    """MJCF text of a cleaning scene: PushEnv's scene with the actuated jaw and the container."""
    root = ET.fromstring(scene_xml(scene, env))
    root.set("model", "upp_clean")
    _jaw_xml(root, env, clean, scene.n_objects)
    _container_xml(root, clean)
    return ET.tostring(root, encoding="unicode")


@dataclass
class MotionLog:
    """What a primitive did: table frames (when recording) and simulated time."""

    frames: list[np.ndarray] = field(default_factory=list)


class CleanEnv(PushEnv):
    """PushEnv with the cleaning rig: ``step`` pushes as usual (jaw held at the pushing gap);
    :meth:`grasp_and_deliver` runs a top-down grasp, lift, carry and release that physics decides.

    ``frame_hook``: called with nothing every 0.1 s of scripted motion (a video recorder)."""

    def __init__(self, config: EnvConfig | None = None, clean: CleanConfig | None = None) -> None:
        super().__init__(config)
        self.clean = clean or CleanConfig()
        self.frame_hook: Callable[[], None] | None = None
        self.sim_time_s = 0.0
        # A renderer at a pushing policy's image size: ((H, W), the model it renders, renderer).
        self._policy_view: tuple[tuple[int, int], mujoco.MjModel, SceneRenderer] | None = None

    # ------------------------------------------------------------------------------- model
    def _build_model(self, scene: SceneSpec) -> tuple[mujoco.MjModel, SceneHandles]:
        model = mujoco.MjModel.from_xml_string(clean_scene_xml(scene, self.config, self.clean))
        self._jaw_qpos = [
            int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]) for j in JAW_JOINTS
        ]
        self._jaw_act = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{j}_act") for j in JAW_JOINTS
        ]
        return model, SceneHandles.resolve(model, scene.n_objects)

    def _load(self, scene: SceneSpec) -> None:
        super()._load(scene)
        gap = self.config.gripper.finger_gap_m
        self._data.qpos[self._jaw_qpos] = gap / 2
        self._data.ctrl[self._jaw_act] = gap / 2
        mujoco.mj_forward(self._model, self._data)
        self._z = self.config.ee_height_m
        self.sim_time_s = 0.0
        self._home = (*scene.ee_start_xy_m, wrap_angle(scene.ee_start_yaw_rad))

    # ------------------------------------------------------------------------------ pushing
    def begin_group(self, prompt: Prompt, max_ticks: int) -> TaskSpec:
        """Start a Group primitive on the current state: the table image now is the prompt's I0,
        the task is resolved from the prompt (ValueError when its pixels do not show two distinct
        objects), and ``step`` runs until the grouping predicate holds or ``max_ticks`` pass."""
        if int(max_ticks) < 1:
            raise ValueError(f"max_ticks must be >= 1, got {max_ticks!r}")
        self._require_scene()
        self._i0 = self.table_image()
        self._seg0 = self._renderer.segmentation(self._data, self._handles.table_camera)
        task = resolve_prompt(prompt, self._seg0, self._table_cam)
        self._prompt, self._task = prompt, task
        self._tick, self._max_ticks = 0, int(max_ticks)
        self._done = False
        return task

    def object_state(self) -> ObjectState:
        """PushEnv's object state, with delivered objects never counted as tipped or off the
        table (in the container they may lie tilted on one another)."""
        state = super().object_state()
        gone = self.delivered()
        return replace(state, tipped=state.tipped & ~gone, off_table=state.off_table & ~gone)

    # -------------------------------------------------------------------------- accessors
    def opening(self) -> float:
        """Current distance between the pad faces (m)."""
        return float(self._data.qpos[self._jaw_qpos].sum())

    def object_top_heights(self) -> np.ndarray:
        """(N,) z (m) of the centres of the objects' top faces, resting flat."""
        return self.object_heights() + self._handles.object_half_size_m[:, 2]

    def object_heights(self) -> np.ndarray:
        """(N,) z (m) of the object centres."""
        return self._data.xpos[self._handles.object_body, 2].copy()

    def delivered(self) -> np.ndarray:
        """(N,) bool: the object's centre lies inside the container's inner volume."""
        (ix, iy), (_, h) = self.clean.container_inner_m, self.clean.container_wall_m
        p = self._data.xpos[self._handles.object_body]
        cx, cy = self.clean.container_xy_m
        return (np.abs(p[:, 0] - cx) < ix / 2) & (np.abs(p[:, 1] - cy) < iy / 2) & (p[:, 2] < h + 0.03)

    def on_table(self) -> np.ndarray:
        """(N,) bool: the object rests on the table top (not delivered, not fallen, not held)."""
        state = self.object_state()
        low = self.object_heights() < self._handles.object_half_size_m[:, 2] + 0.02
        return low & ~state.off_table & ~self.delivered()

    def depth_and_segmentation(self) -> tuple[np.ndarray, np.ndarray]:
        """The table camera's depth (H, W) m and object segmentation (H, W) int16 now."""
        cam = self._handles.table_camera
        return self._renderer.depth(self._data, cam), self._renderer.segmentation(self._data, cam)

    def table_image(self) -> np.ndarray:
        return self._renderer.rgb(self._data, self._handles.table_camera)

    def observe_at(self, image_hw: tuple[int, int]) -> dict[str, np.ndarray]:
        """:meth:`observe` with both camera images rendered at ``image_hw`` (H, W): a pushing policy
        trained on smaller frames sees its own resolution (the same cameras; their intrinsics scale
        with the size), while planning and the height map keep the rig's full-size renders."""
        hw = (int(image_hw[0]), int(image_hw[1]))
        if hw == (self.config.image_height_px, self.config.image_width_px):
            return self.observe()
        if min(hw) < 1:
            raise ValueError(f"image_hw must be positive (H, W), got {image_hw!r}")
        self._require_scene()
        view = self._policy_view
        if view is None or view[0] != hw or view[1] is not self._model:
            if view is not None:
                view[2].close()
            renderer = SceneRenderer(self._model, self._handles, hw[1], hw[0], self.config.render)
            view = self._policy_view = (hw, self._model, renderer)
        renderer = view[2]
        return {
            keys.IMAGE_TABLE: renderer.rgb(self._data, self._handles.table_camera),
            keys.IMAGE_WRIST: renderer.rgb(self._data, self._handles.wrist_camera),
            keys.STATE: self.ee_pose().astype(np.float32),
        }

    def close(self) -> None:
        if self._policy_view is not None:
            self._policy_view[2].close()
            self._policy_view = None
        super().close()

    # ------------------------------------------------------------------------------ motion
    def _run(self, seconds: float) -> None:
        m, d = self._model, self._data
        n = max(1, round(seconds / m.opt.timestep))
        frame_every = round(0.1 / m.opt.timestep)
        for _ in range(n):
            mujoco.mj_step(m, d)
            self.sim_time_s += m.opt.timestep
            if self.frame_hook is not None and round(d.time / m.opt.timestep) % frame_every == 0:
                self.frame_hook()

    def set_opening(self, opening_m: float, wait_s: float = 0.0) -> None:
        """Command the pads to ``opening_m`` (0 closes: the grip force then holds what is between)."""
        if not (math.isfinite(opening_m) and 0.0 <= opening_m <= self.clean.stroke_m + 1e-9):
            raise ValueError(f"opening must be in [0, {self.clean.stroke_m}] m, got {opening_m!r}")
        self._data.ctrl[self._jaw_act] = opening_m / 2
        if wait_s > 0:
            self._run(wait_s)

    def move_to(self, x_m: float, y_m: float, z_m: float, yaw_rad: float) -> None:
        """Drive the mocap target in a straight line to the pose at the configured speeds."""
        c, d, h = self.clean, self._data, self._handles
        start = np.array([*self._target[:2], self._z])
        goal = np.array([x_m, y_m, z_m], dtype=np.float64)
        dyaw = wrap_angle(yaw_rad - self._target[2])
        dt = self._model.opt.timestep
        duration = max(float(np.linalg.norm(goal - start)) / c.speed_m_s, abs(dyaw) / c.yaw_speed_rad_s, dt)
        n = max(1, math.ceil(duration / dt))
        yaw0 = float(self._target[2])
        frame_every = round(0.1 / dt)
        for k in range(1, n + 1):
            s = k / n
            p = start + s * (goal - start)
            yaw = yaw0 + s * dyaw
            d.mocap_pos[h.mocap] = p
            d.mocap_quat[h.mocap] = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
            mujoco.mj_step(self._model, d)
            self.sim_time_s += dt
            if self.frame_hook is not None and k % frame_every == 0:
                self.frame_hook()
        self._target = np.array([goal[0], goal[1], wrap_angle(yaw0 + dyaw)])
        self._z = float(goal[2])

    def go_home(self) -> None:
        """Back to the episode's start pose at the pushing height, jaw at the pushing gap."""
        x, y, yaw = self._home
        self.move_to(*self._target[:2], self.clean.travel_z_m, self._target[2])
        self.set_opening(self.config.gripper.finger_gap_m)
        self.move_to(x, y, self.clean.travel_z_m, yaw)
        self.move_to(x, y, self.config.ee_height_m, yaw)
        self._run(self.clean.settle_time_s)

    def grasp_and_deliver(self, x_m: float, y_m: float, yaw_rad: float, opening_m: float) -> np.ndarray:
        """A top-down grasp at (x, y, gripper yaw) opened to ``opening_m``, lift, carry to the
        container, release, home. Returns the (N,) bool of objects newly delivered."""
        c = self.clean
        if not (0.0 < opening_m <= c.stroke_m):
            raise ValueError(f"grasp opening must be in (0, {c.stroke_m}] m, got {opening_m!r}")
        before = self.delivered()
        tip = c.grasp_tip_z_m
        self.move_to(*self._target[:2], c.travel_z_m, self._target[2])
        self.move_to(x_m, y_m, c.travel_z_m, yaw_rad)
        self.set_opening(min(c.stroke_m, opening_m + c.opening_margin_m), wait_s=0.3)
        self.move_to(x_m, y_m, tip, yaw_rad)
        self.set_opening(0.0, wait_s=c.close_time_s)
        self.move_to(x_m, y_m, c.carry_z_m, yaw_rad)
        cx, cy = c.container_xy_m
        slots = max(1, int((c.container_inner_m[1] - 0.03) // c.release_pitch_m) + 1)
        cy += (int(before.sum()) % slots - (slots - 1) / 2) * c.release_pitch_m  # the next free slot
        self.move_to(cx, cy, c.carry_z_m, 0.0)
        self.move_to(cx, cy, c.release_z_m, 0.0)
        self.set_opening(c.stroke_m, wait_s=c.settle_time_s)
        self.move_to(cx, cy, c.carry_z_m, 0.0)
        self._run(c.settle_time_s)
        delivered = self.delivered() & ~before
        self.go_home()
        return delivered
