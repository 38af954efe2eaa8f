"""``PushEnv``: the gymnasium environment of prompted planar pushing (see ``upp.sim`` for the API).

One ``step`` is one 10 Hz control tick: the commanded EE pose is projected onto the planar
constraint, clipped, and tracked by the mocap target over the tick's physics steps; then both
cameras are rendered. ``step_state`` runs the same physics without rendering.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from numbers import Integral
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from upp import keys
from upp.camera import CameraConfig, Intrinsics, PinholeCamera
from upp.prompt import Prompt
from upp.sim.config import PROMPT_KINDS, EnvConfig
from upp.sim.geometry import heading_of_axis, normalize_quat, quat_to_mat, wrap_angle, yaw_quat
from upp.sim.oracles import obj_oracle, pos_oracle
from upp.sim.predicates import GoalResult, ObjectState, evaluate_goal, object_flags, poses_from_bodies
from upp.sim.prompts import PromptSampler, resolve_prompt
from upp.sim.render import SceneRenderer
from upp.sim.scene import SceneHandles, build_model
from upp.sim.scenes import scene_sampler
from upp.sim.spec import SceneSpec, TaskSpec

ENV_VERSION = 2
"""Bump when the semantics change (physics, predicates, cameras, prompts, time bounds), so success
rates stay comparable; datasets and evaluations record it. 2: grouping episodes get twice the time
bound (``EnvConfig.time_factor_by_task``), a noisy click is clipped onto the image, prompts off the
image and displacement goals off the table are refused."""

ENV_ID = f"upp/Push-v{ENV_VERSION}"
"""The gymnasium id (registered on import of ``upp.sim``)."""

RESET_OPTIONS = ("scene", "prompt", "prompt_kind")
SETTLE_S = 0.1
"""Physics time run at reset, gripper still, so objects settle before I0 is taken."""
POS_TOL_M = 1e-4
ANGLE_TOL_RAD = 1e-3


def _reset_args(seed: Any, options: Any) -> tuple[int | None, dict[str, Any]]:
    """``(seed, options)`` checked (ValueError naming the bad one): the seed a Python int (numpy
    ints included) or None, the options a dict."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0):
        raise ValueError(f"reset seed must be None or an integer >= 0, got {seed!r}")
    if options is not None and not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a mapping (or None), got {type(options).__name__}")
    options = dict(options or {})
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        raise ValueError(
            f"unknown reset options {sorted(unknown, key=repr)}; expected a subset of {list(RESET_OPTIONS)}"
        )
    kind = options.get("prompt_kind")
    if kind is not None and (not isinstance(kind, str) or kind not in PROMPT_KINDS):
        raise ValueError(f"options['prompt_kind'] must be one of {list(PROMPT_KINDS)}, got {kind!r}")
    return (None if seed is None else int(seed)), options


class PushEnv(gym.Env):
    """Prompted planar pushing with a parallel-jaw gripper, a table camera and a wrist camera."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None) -> None:
        self.config = cfg = config or EnvConfig()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": cfg.control_hz}
        h, w = cfg.image_height_px, cfg.image_width_px
        image = gym.spaces.Box(0, 255, (h, w, 3), np.uint8)
        self.observation_space = gym.spaces.Dict(
            {
                keys.IMAGE_TABLE: image,
                keys.IMAGE_WRIST: image,
                keys.STATE: gym.spaces.Box(
                    np.array([cfg.table_x_m[0], cfg.table_y_m[0], -0.1, -1, -1, -1, -1], np.float32),
                    np.array([cfg.table_x_m[1], cfg.table_y_m[1], 0.5, 1, 1, 1, 1], np.float32),
                ),
            }
        )
        (x0, x1), (y0, y1) = cfg.workspace_x_m, cfg.workspace_y_m
        self.action_space = gym.spaces.Box(
            np.array([x0, y0, 0.0, -1, -1, -1, -1], np.float32),
            np.array([x1, y1, 0.3, 1, 1, 1, 1], np.float32),
        )
        self._sampler = scene_sampler(cfg.scene, cfg, cfg.scene_split)
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self._handles: SceneHandles | None = None
        self._renderer: SceneRenderer | None = None
        self._done, self._ready = True, False

    # --------------------------------------------------------------------------------- episodes
    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode: sample (or take) a scene, settle it, take I0, sample (or take) the
        prompt and resolve the episode's task from it with the oracles."""
        self._done, self._ready = True, False  # until this reset completes (a refused one ends the last)
        seed, options = _reset_args(seed, options)
        super().reset(seed=seed)
        scene_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        scene = options.get("scene")
        if scene is None:
            scene = self._sampler.sample(scene_seed)
        elif not isinstance(scene, SceneSpec):
            raise ValueError(f"options['scene'] must be a SceneSpec, got {type(scene).__name__}")
        self._load(scene)

        self._i0 = self._renderer.rgb(self._data, self._handles.table_camera)
        self._seg0 = self._renderer.segmentation(self._data, self._handles.table_camera)
        self._table_cam = self._camera_model(self._handles.table_camera, self.config.table_camera)

        prompt = options.get("prompt")
        if prompt is None:
            kind = options.get("prompt_kind") or self.config.prompt.kind
            sampler = PromptSampler(replace(self.config.prompt, kind=kind))
            rng = np.random.default_rng(np.random.SeedSequence([scene_seed, 0x9E3779B9]))
            prompt = sampler.sample(scene.task, self._seg0, self._table_cam, rng)
        elif not isinstance(prompt, Prompt):
            raise ValueError(f"options['prompt'] must be an upp.prompt.Prompt, got {type(prompt).__name__}")
        self._prompt = prompt
        self._task = resolve_prompt(prompt, self._seg0, self._table_cam)
        self._check_goal_on_table(prompt, self._task)
        self._tick = 0
        self._max_ticks = self.config.max_ticks_for(self._task.task)
        self._done, self._ready = False, True
        return self.observe(), self._info()

    def _check_goal_on_table(self, prompt: Prompt, task: TaskSpec) -> None:
        """A displacement goal Pos(u2) must lie on the table top (``table_x_m`` x ``table_y_m``;
        an object pushed beyond it falls off). A goal on the table but beyond the workspace is
        accepted: the gripper, kept in the workspace, pushes objects a little past its border."""
        if task.task != "displacement":
            return
        (x0, x1), (y0, y1) = self.config.table_x_m, self.config.table_y_m
        x, y = task.goal_xy_m
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise ValueError(
                f"displacement prompt u2={prompt.u2} points at the table-plane point ({x:.3f}, {y:.3f}) m, "
                f"off the table top x in [{x0}, {x1}] m, y in [{y0}, {y1}] m"
            )

    def _load(self, scene: SceneSpec) -> None:
        if self._renderer is not None:
            self._renderer.close()
        cfg = self.config
        self._scene = scene
        self._model, self._handles = self._build_model(scene)
        self._data = mujoco.MjData(self._model)
        self._target = np.array([*scene.ee_start_xy_m, wrap_angle(scene.ee_start_yaw_rad)])  # (x, y, yaw)
        self._init_effector()
        mujoco.mj_forward(self._model, self._data)
        for _ in range(round(SETTLE_S / cfg.physics_dt_s)):
            mujoco.mj_step(self._model, self._data)
        self._renderer = SceneRenderer(
            self._model, self._handles, cfg.image_width_px, cfg.image_height_px, cfg.render
        )

    def _build_model(self, scene: SceneSpec) -> tuple[mujoco.MjModel, SceneHandles]:
        """The episode's model: the scene with the floating gripper (the arm env puts in the
        arm, the table-cleaning env its actuated gripper)."""
        return build_model(scene, self.config)

    def _init_effector(self) -> None:
        """Put the gripper at the start target before the first ``mj_forward`` (the model already
        starts the floating gripper there; the arm env sets its joints)."""

    def _camera_model(self, cam_id: int, cam_cfg: CameraConfig) -> PinholeCamera:
        d = self._data
        rot = d.cam_xmat[cam_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])  # MuJoCo (x, y up, -z) -> OpenCV
        intr = Intrinsics.from_config(cam_cfg, self.config.image_width_px, self.config.image_height_px)
        return PinholeCamera(intr, rot.copy(), d.cam_xpos[cam_id].copy())

    # ------------------------------------------------------------------------------------ steps
    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """One control tick with rendering: (obs, reward, terminated, truncated, info)."""
        _, reward, terminated, truncated, info = self.step_state(action)
        return self.observe(), reward, terminated, truncated, info

    def step_state(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control tick without rendering: (EE pose (7,) float32, reward, terminated, truncated, info)."""
        if self._done:
            raise RuntimeError("the episode is over (or never started): call reset() first")
        target, changed = self._project(action)
        self._track(target)
        self._tick += 1
        info = self._info()
        info["action_applied"] = self.ee_target()
        info["action_changed"] = changed
        terminated = bool(info["failure"]) or (info["success"] and self.config.terminate_on_success)
        truncated = not terminated and self._tick >= self._max_ticks
        self._done = terminated or truncated
        return self.ee_pose().astype(np.float32), float(info["success"]), terminated, truncated, info

    def _project(self, action: np.ndarray) -> tuple[np.ndarray, dict[str, bool]]:
        """The (x, y, yaw) target of ``action`` on the planar constraint, within the workspace and step limits."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (keys.ACTION_DIM,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 7 finite numbers [x, y, z, qw, qx, qy, qz], got {action!r}")
        cfg = self.config
        quat = normalize_quat(a[3:])
        mat = quat_to_mat(quat)
        tilt = math.acos(float(np.clip(mat[2, 2], -1.0, 1.0)))  # tool axis vs. vertical
        yaw = heading_of_axis(mat, 0) if abs(mat[2, 0]) < 1 - 1e-9 else heading_of_axis(mat, 1) - math.pi / 2
        xy_ws = np.clip(
            a[:2], [cfg.workspace_x_m[0], cfg.workspace_y_m[0]], [cfg.workspace_x_m[1], cfg.workspace_y_m[1]]
        )
        step = xy_ws - self._target[:2]
        dist = float(np.linalg.norm(step))
        xy = self._target[:2] + step * (cfg.max_step_m / dist) if dist > cfg.max_step_m else xy_ws
        dyaw = wrap_angle(yaw - self._target[2])
        dyaw_clipped = float(np.clip(dyaw, -cfg.max_yaw_step_rad, cfg.max_yaw_step_rad))
        changed = {
            "height": abs(a[2] - cfg.ee_height_m) > POS_TOL_M,
            "tilt": tilt > ANGLE_TOL_RAD,
            "workspace": bool(np.any(xy_ws != a[:2])),
            "step": dist > cfg.max_step_m,
            "yaw_step": abs(dyaw - dyaw_clipped) > ANGLE_TOL_RAD,
            "quaternion_norm": abs(float(np.linalg.norm(a[3:])) - 1.0) > 1e-3,
        }
        return np.array([xy[0], xy[1], self._target[2] + dyaw_clipped]), changed

    def _track(self, target: np.ndarray) -> None:
        """Move the mocap target linearly from the previous target to ``target`` over one tick."""
        m, d, h = self._model, self._data, self._handles
        n = self.config.substeps
        s = np.arange(1, n + 1)[:, None] / n  # (n, 1)
        path = self._target + s * (target - self._target)  # (n, 3) x, y, yaw
        pos = np.column_stack([path[:, :2], np.full(n, self.config.ee_height_m)])
        half = path[:, 2] / 2
        quat = np.column_stack([np.cos(half), np.zeros((n, 2)), np.sin(half)])
        for k in range(n):
            d.mocap_pos[h.mocap] = pos[k]
            d.mocap_quat[h.mocap] = quat[k]
            mujoco.mj_step(m, d)
        self._target = np.array([target[0], target[1], wrap_angle(target[2])])

    # ----------------------------------------------------------------------------- observation
    def observe(self) -> dict[str, np.ndarray]:
        """Render the current observation: both camera images and the measured EE pose."""
        self._require_scene()
        return {
            keys.IMAGE_TABLE: self._renderer.rgb(self._data, self._handles.table_camera),
            keys.IMAGE_WRIST: self._renderer.rgb(self._data, self._handles.wrist_camera),
            keys.STATE: self.ee_pose().astype(np.float32),
        }

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the table and wrist images side by side, (H, 2W, 3) uint8."""
        if self.render_mode is None:
            return None
        obs = self.observe()
        return np.concatenate([obs[keys.IMAGE_TABLE], obs[keys.IMAGE_WRIST]], axis=1)

    def _info(self) -> dict[str, Any]:
        state = self.object_state()
        result = evaluate_goal(self._task, state, self.config.thresholds)
        return {
            "object_poses": state.poses,
            "tipped": state.tipped,
            "off_table": state.off_table,
            "prompt": self._prompt,
            "task": self._task,
            "success": result.success,
            "failure": result.failure,
            "errors": result.errors,
            "tick": self._tick,
            "max_ticks": self._max_ticks,
        }

    # ------------------------------------------------------------------------------- accessors
    def _require_scene(self) -> None:
        if not self._ready:
            raise RuntimeError("no episode is ready (none started, or the last reset failed): call reset()")

    @property
    def scene(self) -> SceneSpec:
        """The episode's scene (objects, intended task, gripper start)."""
        self._require_scene()
        return self._scene

    @property
    def task(self) -> TaskSpec:
        """The episode's task as resolved from the prompt (success is judged on it)."""
        self._require_scene()
        return self._task

    @property
    def max_ticks(self) -> int:
        """Ticks before this episode is truncated: ``config.max_ticks_for`` its task."""
        self._require_scene()
        return self._max_ticks

    @property
    def prompt(self) -> Prompt:
        self._require_scene()
        return self._prompt

    @property
    def initial_table_image(self) -> np.ndarray:
        """I0: the table image (H, W, 3) uint8 the prompt refers to."""
        self._require_scene()
        return self._i0.copy()

    @property
    def initial_segmentation(self) -> np.ndarray:
        """Object index per pixel of I0 (H, W) int16, -1 for no object."""
        self._require_scene()
        return self._seg0.copy()

    @property
    def table_camera(self) -> PinholeCamera:
        """The table camera's pinhole model (fixed over an episode)."""
        self._require_scene()
        return self._table_cam

    def wrist_camera(self) -> PinholeCamera:
        """The wrist camera's pinhole model at the current gripper pose."""
        self._require_scene()
        return self._camera_model(self._handles.wrist_camera, self.config.wrist_camera)

    @property
    def model(self) -> mujoco.MjModel:
        self._require_scene()
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The live ``MjData`` (read-only use; copy arrays out, they change under you)."""
        self._require_scene()
        return self._data

    def object_state(self) -> ObjectState:
        """True state of the objects: poses (N, 3), tipped and off-table flags, footprints."""
        self._require_scene()
        h = self._handles
        poses, mats = poses_from_bodies(self._data.xpos[h.object_body], self._data.xquat[h.object_body])
        tipped, off = object_flags(
            self._data.xpos[h.object_body],
            mats,
            h.object_half_size_m,
            self.config.table_x_m,
            self.config.table_y_m,
            self.config.thresholds,
        )
        return ObjectState(
            poses=poses, tipped=tipped, off_table=off, footprints_m=2 * h.object_half_size_m[:, :2]
        )

    def object_poses(self) -> np.ndarray:
        """(N, 3) float64 [x_m, y_m, theta_rad] of the objects, theta in (-pi, pi]."""
        return self.object_state().poses

    def object_flags(self) -> tuple[np.ndarray, np.ndarray]:
        """(tipped (N,), off_table (N,)) bool."""
        s = self.object_state()
        return s.tipped, s.off_table

    def ee_pose(self) -> np.ndarray:
        """Measured EE pose (7,) float64 [x, y, z, qw, qx, qy, qz] (qw >= 0)."""
        self._require_scene()
        b = self._handles.gripper_body
        q = self._data.xquat[b].copy()
        return np.concatenate([self._data.xpos[b].copy(), q if q[0] >= 0 else -q])

    def ee_target(self) -> np.ndarray:
        """The current commanded EE pose (7,) float64 (the mocap target at the end of the tick)."""
        self._require_scene()
        return np.array(
            [self._target[0], self._target[1], self.config.ee_height_m, *yaw_quat(self._target[2])]
        )

    def fingertip_positions(self) -> np.ndarray:
        """World positions (2, 3) of the bottom centres of the (left, right) finger pads."""
        self._require_scene()
        ids = list(self._handles.finger_geoms)
        half = self._model.geom_size[ids, 2]
        down = self._data.geom_xmat[ids].reshape(-1, 3, 3)[:, :, 2]
        return self._data.geom_xpos[ids] - half[:, None] * down

    def obj(self, u: tuple[float, float]) -> int | None:
        """``Obj(I0, u)``."""
        self._require_scene()
        return obj_oracle(self._seg0, u)

    def pos(self, u: tuple[float, float]) -> np.ndarray:
        """``Pos(I0, u)``: table xy (2,)."""
        self._require_scene()
        return pos_oracle(self._table_cam, u)

    def evaluate(self) -> GoalResult:
        """The goal predicate on the current state."""
        self._require_scene()
        return evaluate_goal(self._task, self.object_state(), self.config.thresholds)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="upp.sim.env:PushEnv")
