"""Can this dataset train this policy? What is read, mapped, resampled, ignored or missing.

:func:`plan_reading` looks at a dataset's metadata only (no frame is decoded) through a
:class:`~upp.data.feature_map.FeatureMap` and against what a policy reads (:class:`Needs`), and
returns a :class:`ReadPlan`: the dataset keys each upp input comes from, the skill of every
episode, whether the frames are resampled to the control rate, notes for the user (cameras used
and ignored, fps, tasks, prompt) and the problems that make training impossible, each naming the
feature and what would fix it. ``upp-data check --for ...`` prints it; ``PushDataModule.setup``
refuses a dataset with problems before it decodes anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from upp import keys
from upp.data import layout
from upp.data.feature_map import ROLE_KEYS, FeatureMap
from upp.data.reader import DatasetError, LeRobotReader
from upp.prompt import TASKS

CAMERA_DTYPES = ("video", "image")
JOINT_CONVERSION = (
    "convert it to EE poses through the OM-Y's forward kinematics into a new dataset with "
    "`upp-data convert-joints SRC --out DST` (upp.arm.dataset)"
)


@dataclass(frozen=True)
class Needs:
    """The dataset inputs a policy reads: cameras per step, object poses, prompt, goal image."""

    cameras: tuple[str, ...] = keys.CAMERAS
    env_state: bool = False
    prompt: bool = True
    goal_image: bool = False
    what: str = ""  # the policy in words, for messages

    @classmethod
    def of_policy(cls, policy: Any) -> Needs:
        """The needs of an ``upp.policy.Policy`` (its encoder's and conditioner's input keys)."""
        inputs = tuple(policy.encoder.input_keys)
        crop = getattr(policy, "crop", None)  # the prompt-aware crop reads its cameras too
        inputs += tuple(crop.cameras) if crop is not None else ()
        goal = tuple(policy.goal_keys)
        return cls(
            cameras=tuple(k for k in keys.CAMERAS if k in inputs),
            env_state=keys.ENV_STATE in inputs,
            prompt=keys.GOAL in goal,
            goal_image=keys.GOAL_IMAGE in goal,
            what=f"model/conditioning={policy.conditioning}, encoder {type(policy.encoder).__name__}",
        )


@dataclass
class ReadPlan:
    """How a dataset is read for training (see the module docstring)."""

    root: Path
    fps: float
    control_fps: float
    cameras: dict[str, str] = field(default_factory=dict)  # upp camera key -> dataset key
    lowdim: dict[str, str] = field(default_factory=dict)  # upp key -> dataset key
    prompt: str | None = None  # dataset key of the prompt pixels, when read
    skills: list[str | None] = field(default_factory=list)  # per episode
    notes: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def resample(self) -> bool:
        return self.fps != self.control_fps

    def report(self) -> str:
        lines = [f"  {n}" for n in self.notes]
        lines += [f"  CANNOT: {p}" for p in self.problems]
        return "\n".join(lines)

    def raise_if_unfit(self) -> None:
        """:class:`DatasetError` listing every problem (nothing when there is none)."""
        if self.problems:
            raise DatasetError(
                self.root / layout.INFO_PATH,
                "cannot train on this dataset: " + "; ".join(self.problems),
            )


def _feature(reader: LeRobotReader, key: str) -> dict | None:
    return reader.features.get(key)


def _cameras(reader: LeRobotReader) -> list[str]:
    return [k for k, ft in reader.features.items() if ft["dtype"] in CAMERA_DTYPES]


def _check_cameras(
    reader: LeRobotReader,
    fmap: FeatureMap,
    needs: Needs | None,
    plan: ReadPlan,
    image_hw: tuple[int, int] | None,
) -> None:
    present = _cameras(reader)
    wanted = {ROLE_KEYS[r]: k for r, k in fmap.cameras.items()}
    needed = set(needs.cameras) if needs is not None else set(wanted)
    if needs is None or needs.goal_image or needs.prompt:
        needed.add(keys.IMAGE_TABLE)  # the prompt's pixels and the goal image refer to it
    for upp_key, src in wanted.items():
        role = upp_key.rsplit(".", 1)[-1]
        ft = _feature(reader, src)
        if upp_key not in needed:
            plan.notes.append(f"camera {role:<6} {src} (mapped; this policy reads no {role} images)")
            continue
        if ft is None or ft["dtype"] not in CAMERA_DTYPES:
            if needs is None and upp_key != keys.IMAGE_TABLE:
                plan.notes.append(f"camera {role:<6} {src} is not in the dataset: not read")
                continue
            plan.problems.append(
                f"camera {role!r} maps to {src!r}, which the dataset lacks; its cameras are {present}: "
                f"set data.features.cameras.{role}=<one of them> (or data/features=<preset>)"
            )
            continue
        shape = list(ft["shape"])
        if len(shape) != 3 or shape[2] != 3:
            plan.problems.append(f"camera {src!r} has shape {shape}; upp reads (H, W, 3) colour images")
            continue
        plan.cameras[upp_key] = src
        stored = " (images inside the parquet)" if ft["dtype"] == "image" else ""
        plan.notes.append(f"camera {role:<6} {src} {shape[1]}x{shape[0]}{stored}{_resize(shape, image_hw)}")
    for upp_key in sorted(needed - set(wanted)):
        role = upp_key.rsplit(".", 1)[-1]
        plan.problems.append(
            f"{needs.what if needs else 'the policy'} reads the {role} camera, which "
            f"data.features.cameras.{role} does not map; the dataset's cameras are {present}"
        )
    for src in fmap.ignored_cameras(present):
        plan.notes.append(
            f"camera {src} IGNORED (no role reads it; map it with data.features.cameras.<table|wrist>)"
        )


def _resize(shape: list[int], image_hw: tuple[int, int] | None) -> str:
    """How the frames are cached for training: ``", resized to WxH"`` (and a stretched aspect)."""
    if image_hw is None or tuple(shape[:2]) == tuple(image_hw):
        return ""
    (h, w), (th, tw) = shape[:2], image_hw
    stretch = abs((w / h) / (tw / th) - 1.0) > 0.01
    return f", resized to {tw}x{th}" + (" (aspect ratio changes: stretched, not cropped)" if stretch else "")


def _check_vector(
    reader: LeRobotReader, what: str, src: str, dim: int, convention: str, plan: ReadPlan, hint: str = ""
) -> bool:
    """Is ``src`` a float feature of width ``dim``? Adds a problem naming it when not."""
    ft = _feature(reader, src)
    if ft is None:
        have = [k for k, f in reader.features.items() if f["dtype"] not in CAMERA_DTYPES]
        plan.problems.append(f"{what} maps to {src!r}, which the dataset lacks (it has {have}){hint}")
        return False
    shape = list(ft["shape"])
    if ft["dtype"] not in ("float32", "float64") or shape != [dim]:
        names = ft.get("names")
        plan.problems.append(
            f"{what} {src!r} is {ft['dtype']} {shape}"
            + (f" (names {names})" if names else "")
            + f"; upp needs {convention}{hint}"
        )
        return False
    return True


def _joint_hint(reader: LeRobotReader, src: str) -> str:
    ft = _feature(reader, src) or {}
    names = " ".join(str(n) for n in (ft.get("names") or [])).lower()
    if list(ft.get("shape", [])) != [keys.STATE_DIM] and ("joint" in names or ft.get("shape") == [8]):
        return f": it looks like joint space (+ gripper); {JOINT_CONVERSION}"
    return ""


def _check_lowdim(reader: LeRobotReader, fmap: FeatureMap, needs: Needs | None, plan: ReadPlan) -> None:
    pose = f"the {keys.STATE_DIM}-D EE pose [x, y, z, qw, qx, qy, qz] (m, world frame)"
    for what, upp_key, src in (("state", keys.STATE, fmap.state), ("action", keys.ACTION, fmap.action)):
        if _check_vector(reader, what, src, keys.STATE_DIM, pose, plan, _joint_hint(reader, src)):
            plan.lowdim[upp_key] = src
    wants_env = needs is None or needs.env_state
    src = fmap.env_state
    objects = f"{keys.ENV_STATE_DIM}-D object poses ({keys.MAX_OBJECTS} x [x_m, y_m, theta_rad, present])"
    if src is None:
        if needs is not None and needs.env_state:
            plan.problems.append(
                f"{needs.what} reads object poses but data.features.env_state is null; map it to {objects}"
            )
        return
    ft = _feature(reader, src)
    if not wants_env:
        plan.notes.append(f"objects {src} not read by this policy" if ft else "objects none (not read)")
        return
    if needs is None:  # standalone: read it when it fits, else leave it out
        if ft is not None and list(ft["shape"]) == [keys.ENV_STATE_DIM]:
            plan.lowdim[keys.ENV_STATE] = src
            plan.notes.append(f"objects {src}")
        elif ft is not None:
            plan.notes.append(f"objects {src} is {list(ft['shape'])}, not {objects}: not read")
        return
    if _check_vector(reader, "object poses", src, keys.ENV_STATE_DIM, objects, plan):
        plan.lowdim[keys.ENV_STATE] = src
        plan.notes.append(f"objects {src}")


def _check_prompt(reader: LeRobotReader, fmap: FeatureMap, needs: Needs | None, plan: ReadPlan) -> None:
    src = fmap.prompt
    ft = _feature(reader, src) if src is not None else None
    needed = needs is None or needs.prompt
    if ft is not None and list(ft["shape"]) == [4]:
        if needed:
            plan.prompt = src
        plan.notes.append(f"prompt  {src}" + ("" if needed else " (present; this policy reads no prompt)"))
        return
    if ft is not None:
        plan.problems.append(
            f"prompt {src!r} has shape {list(ft['shape'])}; upp needs [u1x, u1y, u2x, u2y] px"
        )
    elif needs is not None and needs.prompt:
        plan.problems.append(
            f"{needs.what} needs the prompt {src or keys.PROMPT!r}, which the dataset lacks: add it with "
            "`upp-data annotate` (a new dataset), or train model/conditioning=goal_image or none"
        )
    else:
        plan.notes.append("prompt  none (not needed by this policy)" if needs else "prompt  none")


def _check_tasks(reader: LeRobotReader, fmap: FeatureMap, needs: Needs | None, plan: ReadPlan) -> None:
    tasks = reader.episode_tasks()
    plan.skills = [fmap.skill(t) for t in tasks]
    mapping: dict[str, str | None] = {t: s for t, s in zip(tasks, plan.skills, strict=True)}
    for task, skill in sorted(mapping.items()):
        n = tasks.count(task)
        shown = task if len(task) <= 60 else task[:57] + "..."
        plan.notes.append(f"task    {shown!r} x{n} -> {skill or 'no skill'}")
    unmapped = sorted(t for t, s in mapping.items() if s is None)
    if unmapped and (needs is None or needs.prompt) and plan.prompt is not None:
        plan.problems.append(
            f"tasks {unmapped[:5]} map to none of the skills {list(TASKS)}: add rules "
            "data.features.tasks={'<regex>': <skill>} (see conf/data/features/omy.yaml)"
        )


def _check_fps(reader: LeRobotReader, fmap: FeatureMap, plan: ReadPlan) -> None:
    fps, control = plan.fps, plan.control_fps
    if fps == control:
        plan.notes.append(f"fps     {fps:g} = the control rate: read frame by frame")
    elif fps > control and fmap.resample:
        plan.notes.append(
            f"fps     {fps:g} resampled to the {control:g} Hz control rate (images: nearest frame; "
            "poses interpolated; upp.data.resample)"
        )
    else:
        why = "data.features.resample is false" if fps > control else "upp never upsamples"
        plan.problems.append(
            f"the dataset is recorded at {fps:g} fps and the policy controls at {control:g} Hz ({why}); "
            "record at >= 10 fps or set data.features.resample=true"
        )


def plan_reading(
    reader: LeRobotReader,
    fmap: FeatureMap,
    needs: Needs | None = None,
    control_fps: float = keys.FPS,
    image_hw: tuple[int, int] | None = None,
) -> ReadPlan:
    """The :class:`ReadPlan` of ``reader``'s dataset for a policy with ``needs`` (None: read what
    is mapped and present, as a standalone DataModule does), its frames cached at ``image_hw``."""
    plan = ReadPlan(reader.root, float(reader.fps), float(control_fps))
    _check_cameras(reader, fmap, needs, plan, image_hw)
    _check_lowdim(reader, fmap, needs, plan)
    _check_prompt(reader, fmap, needs, plan)
    _check_tasks(reader, fmap, needs, plan)
    _check_fps(reader, fmap, plan)
    return plan
