"""Configuration dataclasses of the pushing simulator (built by Hydra from ``conf/env/*.yaml``).

Every field has a documented default taken from the reference rig of docs/conventions.md (the authors' OM-Y
setup) or from the paper. ``__post_init__`` turns Hydra's list containers into tuples and
rejects out-of-range values with a message naming the field, so a bad override fails at
construction rather than as a NaN mid-episode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

from upp import validate
from upp.camera import CameraConfig
from upp.prompt import TASKS
from upp.validate import as_float_tuple, check_positive, check_range

PROMPT_KINDS: tuple[str, ...] = ("human", "vlm")
GROUPING_TIME_FACTOR = 2.0
"""Grouping's share of ``EnvConfig.time_limit_s`` (see ``EnvConfig``)."""


def wrist_camera_config() -> CameraConfig:
    """The rig's wrist camera (docs/conventions.md): a RealSense D405 (fx = fy = 434 px at 640x480, i.e. about
    58 x 73 degrees), about 0.15 m above the fingertips and 0.07 m to the +x side of the tool
    axis, looking along the tool (straight down), image top towards +x so that the fingertips
    appear at the bottom centre of the image.

    The rig gives the offset as (0.00, 0.15, 0.07) m in the OM-Y tool frame, whose y axis runs
    along the tool; here it is expressed in upp's EE frame (z up), see ``upp.sim``.
    """
    return CameraConfig(
        fx_px=434.0,
        fy_px=434.0,
        cx_px=320.0,
        cy_px=240.0,
        pos_m=(0.07, 0.0, 0.15),
        lookat_m=(0.07, 0.0, 0.0),
        up=(1.0, 0.0, 0.0),
        attach="ee",
    )


@dataclass(frozen=True)
class GripperConfig:
    """Two-finger parallel-jaw end-effector, close to the ROBOTIS RH-P12-RN-A.

    The fingers are box pads (box pads behave better in contact than meshes) on one dynamic
    body that a mocap weld drives; the jaw is held at a fixed opening ``finger_gap_m`` (inner
    faces) while pushing, narrower than a block so that a block cannot slip between the fingers.
    Finger axes in the EE frame: width along x, thickness along y (the opening axis), length along z.
    """

    finger_gap_m: float = 0.012
    finger_width_m: float = 0.022
    finger_thickness_m: float = 0.010
    finger_length_m: float = 0.060
    palm_size_m: tuple[float, float, float] = (0.060, 0.090, 0.080)
    mass_kg: float = 0.5
    friction: float = 0.3
    weld_timeconst_s: float = 0.01
    rgba: tuple[float, float, float, float] = (0.15, 0.15, 0.17, 1.0)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "palm_size_m", as_float_tuple("GripperConfig.palm_size_m", self.palm_size_m, 3)
        )
        object.__setattr__(self, "rgba", as_float_tuple("GripperConfig.rgba", self.rgba, 4))
        check_positive(
            self,
            "finger_width_m",
            "finger_thickness_m",
            "finger_length_m",
            "mass_kg",
            "friction",
            "weld_timeconst_s",
        )
        if not (math.isfinite(self.finger_gap_m) and self.finger_gap_m >= 0.0):
            raise ValueError(f"GripperConfig.finger_gap_m must be >= 0, got {self.finger_gap_m!r}")

    @property
    def span_m(self) -> float:
        """Outer width of the closed jaw across the opening axis (m)."""
        return self.finger_gap_m + 2.0 * self.finger_thickness_m


@dataclass(frozen=True)
class GoalThresholds:
    """Thresholds of the goal predicates and failure checks, for 120 x 30 x 30 mm blocks.

    - ``displacement_eps_m`` 3 cm: a quarter of the block's length, a placement an operator
      would call "at the clicked location".
    - ``grouping_eps_m`` 5 cm: the authors' own grouping test (centres under 5 cm apart; two
      blocks side by side touch at 3 cm).
    - ``grouping_delta_rad`` 15 degrees (mod pi): aligned enough for one parallel-jaw grasp
      to take both blocks.
    - ``singulation_r_m`` 10 cm between centres: side-by-side blocks then leave a gap of about
      7 cm, room for a finger on each side of the singulated block.
    - ``tipped_tilt_rad`` 20 degrees: an object whose long axis tilts more has tipped over;
      ``lifted_m`` 1 cm: an object whose lowest point is higher rests on another object.
    - ``table_margin_m``: an object whose centre leaves the table top by more has fallen off.
    """

    displacement_eps_m: float = 0.03
    grouping_eps_m: float = 0.05
    grouping_delta_rad: float = math.radians(15.0)
    singulation_r_m: float = 0.10
    tipped_tilt_rad: float = math.radians(20.0)
    lifted_m: float = 0.01
    table_margin_m: float = 0.0

    def __post_init__(self) -> None:
        check_positive(
            self,
            "displacement_eps_m",
            "grouping_eps_m",
            "grouping_delta_rad",
            "singulation_r_m",
            "tipped_tilt_rad",
            "lifted_m",
        )


@dataclass(frozen=True)
class RenderConfig:
    """Rendering quality. Off by default for speed (about 4x faster on CPU): shadows cost most,
    then multisampling (``antialias`` = 4x MSAA, else ``offsamples = 0``)."""

    shadows: bool = False
    antialias: bool = False


@dataclass(frozen=True)
class PromptSamplerConfig:
    """How prompts are sampled from a scene's true-state task (see ``upp.sim.prompts``).

    ``kind``: ``"human"`` clicks near the object's visible centroid with Gaussian noise of
    ``noise_px`` (a standard deviation in pixels, >= 0; operators click near the centre);
    ``"vlm"`` picks any visible pixel of the object uniformly (the paper saw VLM points land
    anywhere on the object, edges included). Clicks always land on the image (see
    ``upp.sim.prompts.PromptSampler``). Displacement u2 is the goal's projection with the same
    Gaussian noise for both kinds;
    singulation u2 is the table point ``singulation_length_m`` from Pos(u1) along the push
    direction. ``min_visible_px``: fewer visible pixels of a prompted object is an error.
    """

    kind: str = "human"
    noise_px: float = 2.0
    singulation_length_m: float = 0.10
    min_visible_px: int = 12

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in PROMPT_KINDS:
            raise ValueError(f"env.prompt.kind must be one of {list(PROMPT_KINDS)}, got {self.kind!r}")
        for name, value in (
            ("noise_px", validate.number("env.prompt.noise_px", self.noise_px, 0.0)),
            (
                "singulation_length_m",
                validate.number("env.prompt.singulation_length_m", self.singulation_length_m, positive=True),
            ),
            ("min_visible_px", validate.integer("env.prompt.min_visible_px", self.min_visible_px, 1)),
        ):
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class EnvConfig:
    """Everything ``PushEnv`` needs. Defaults follow the reference rig (docs/conventions.md) and the paper.

    - Images: ``image_width_px`` x ``image_height_px`` = 320 x 240 for both cameras.
    - Workspace x 0.15-0.45 m, y -0.30-0.30 m (where teleoperation kept the tool); the table top
      spans ``table_x_m`` x ``table_y_m`` around it.
    - The EE point rides ``ee_height_m`` = 8 mm above the table; each 10 Hz tick moves the target
      at most ``max_step_m`` = 2 cm (20 cm/s) and ``max_yaw_step_rad`` = 0.2 rad (about 115 deg/s).
    - Physics at ``physics_dt_s`` = 2 ms, ``control_hz`` = 10 (50 physics steps a tick).
    - ``time_limit_s``: episodes are truncated after ``time_limit_s * control_hz`` ticks, times
      the task's factor in ``time_factor_by_task`` (1 for a task it does not name). Grouping gets
      ``GROUPING_TIME_FACTOR`` (60 s at the default 30 s): an operator needs longer to group, the
      block being turned, carried round the target and pressed into the slot, and the scripted
      expert does too. A factor, not a second limit, so that lowering ``time_limit_s`` (quick
      tests) lowers every task's bound. Policy evaluation runs in the same env, so it gets the
      same bounds.
    - ``scene``: the scene-sampler preset used when ``reset`` gets no scene (``upp.sim.scenes``),
      drawn from the seed stream ``scene_split`` (``"train"`` or ``"eval"``).
    """

    ENV_ENTRY_POINT: ClassVar[str] = "upp.sim.env:PushEnv"
    """The env this config builds (``upp.sim.make_env``); subclasses name theirs (the arm env)."""

    image_width_px: int = 320
    image_height_px: int = 240
    table_camera: CameraConfig = field(default_factory=CameraConfig)
    wrist_camera: CameraConfig = field(default_factory=wrist_camera_config)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    thresholds: GoalThresholds = field(default_factory=GoalThresholds)
    render: RenderConfig = field(default_factory=RenderConfig)
    prompt: PromptSamplerConfig = field(default_factory=PromptSamplerConfig)
    workspace_x_m: tuple[float, float] = (0.15, 0.45)
    workspace_y_m: tuple[float, float] = (-0.30, 0.30)
    table_x_m: tuple[float, float] = (-0.05, 0.65)
    table_y_m: tuple[float, float] = (-0.45, 0.45)
    ee_height_m: float = 0.008
    max_step_m: float = 0.02
    max_yaw_step_rad: float = 0.2
    physics_dt_s: float = 0.002
    control_hz: float = 10.0
    time_limit_s: float = 30.0
    time_factor_by_task: Mapping[str, float] = field(
        default_factory=lambda: {"grouping": GROUPING_TIME_FACTOR}
    )
    terminate_on_success: bool = True
    scene: str = "train/mixed"
    scene_split: str = "train"

    def __post_init__(self) -> None:
        for name in ("workspace_x_m", "workspace_y_m", "table_x_m", "table_y_m"):
            value = as_float_tuple(f"EnvConfig.{name}", getattr(self, name), 2)
            check_range(f"EnvConfig.{name}", value)
            object.__setattr__(self, name, value)
        check_positive(
            self,
            "image_width_px",
            "image_height_px",
            "ee_height_m",
            "max_step_m",
            "max_yaw_step_rad",
            "physics_dt_s",
            "control_hz",
            "time_limit_s",
        )
        factors = self.time_factor_by_task
        if not isinstance(factors, Mapping):
            raise ValueError(f"EnvConfig.time_factor_by_task must map task names to factors, got {factors!r}")
        unknown = set(factors) - set(TASKS)
        if unknown:
            raise ValueError(
                f"EnvConfig.time_factor_by_task names unknown tasks {sorted(unknown)}; expected {list(TASKS)}"
            )
        for task, factor in factors.items():
            if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0):
                raise ValueError(
                    f"EnvConfig.time_factor_by_task[{task!r}] must be a positive number, got {factor!r}"
                )
        object.__setattr__(self, "time_factor_by_task", {str(k): float(v) for k, v in factors.items()})
        ratio = 1.0 / (self.control_hz * self.physics_dt_s)
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"1 / (control_hz * physics_dt_s) must be an integer number of physics steps, "
                f"got control_hz={self.control_hz}, physics_dt_s={self.physics_dt_s}"
            )
        if not (
            self.table_x_m[0] <= self.workspace_x_m[0]
            and self.workspace_x_m[1] <= self.table_x_m[1]
            and self.table_y_m[0] <= self.workspace_y_m[0]
            and self.workspace_y_m[1] <= self.table_y_m[1]
        ):
            raise ValueError(
                f"the workspace {self.workspace_x_m} x {self.workspace_y_m} must lie on the table "
                f"{self.table_x_m} x {self.table_y_m}"
            )
        if self.scene_split not in ("train", "eval"):
            raise ValueError(f"EnvConfig.scene_split must be 'train' or 'eval', got {self.scene_split!r}")

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(1.0 / (self.control_hz * self.physics_dt_s))

    @property
    def max_ticks(self) -> int:
        """Control ticks before the global time limit ``time_limit_s`` truncates an episode (a task
        with a factor in ``time_factor_by_task`` gets :meth:`max_ticks_for` instead)."""
        return round(self.time_limit_s * self.control_hz)

    def time_limit_for(self, task: str) -> float:
        """Time limit (s) of an episode of ``task``: ``time_limit_s`` times the task's factor."""
        if task not in TASKS:
            raise ValueError(f"task must be one of {list(TASKS)}, got {task!r}")
        return self.time_limit_s * self.time_factor_by_task.get(task, 1.0)

    def max_ticks_for(self, task: str) -> int:
        """Control ticks before the time limit truncates an episode of ``task``."""
        return round(self.time_limit_for(task) * self.control_hz)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of both camera images, as ``upp.prompt.Prompt.image_size``."""
        return (int(self.image_width_px), int(self.image_height_px))
