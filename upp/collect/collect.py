"""Demonstration collection: the scripted experts in ``PushEnv``, written to a LeRobot v3 dataset.

``collect(cfg)`` is what ``upp-collect`` runs (``conf/collect.yaml``). For each skill it walks the
training seed stream of the skill's scene preset (seeds ``seed_offset``, ``seed_offset + 1``, ...;
the ``"train"`` split, which never reproduces an evaluation scene), runs the expert on each scene
in a pool of worker processes, and keeps the first ``episodes[skill]`` successful episodes in seed
order. Workers return episode arrays; the parent process owns the one
:class:`~upp.data.writer.LeRobotWriter` and commits each kept episode atomically, with its prompt,
scene seed and the skill as the LeRobot task string. Results are written in submission order, so
the dataset does not depend on the number of workers or on their timing.

Policy takeover (``takeover.checkpoint=PATH``, :mod:`upp.collect.takeover`): a trained policy drives
the first steps of every episode and the expert takes over; only the expert's part is kept, with
the lead-in length in the episode's metadata. Collect these into their own dataset and train on
both with ``data.extra_roots``.

Resuming: running the same command again continues the dataset. Seeds already recorded (the
writer's record of finished scenes) are skipped, an episode interrupted mid-commit is recovered
or dropped by the writer, and seeds whose episode failed are remembered in
``meta/upp_collection.json`` so they are not re-run; nothing is recorded twice (the writer refuses
a duplicate (task, scene seed)).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import json
import logging
import multiprocessing as mp
import os
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from upp import keys, validate
from upp.fileio import atomic_write_text
from upp.procs import die_with_parent, warn_oversubscription
from upp.prompt import TASKS

log = logging.getLogger(__name__)

STATE_FILE = "meta/upp_collection.json"
"""Collection provenance kept with the dataset: settings, and the seeds whose episode failed."""
RESUME_KEYS = ("env_version", "scenes", "seed_offset", "env", "expert", "takeover")
"""Settings a resumed collection must share with the dataset (episode counts may grow)."""


# ----------------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class SkillPlan:
    """Collect ``episodes`` successful demonstrations of ``task`` on scenes of preset ``scene``."""

    task: str
    scene: str
    episodes: int

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(
                f"collect.episodes has an unknown skill {self.task!r}; expected one of {list(TASKS)}"
            )
        if int(self.episodes) != self.episodes or self.episodes < 0:
            raise ValueError(
                f"collect.episodes.{self.task} must be a non-negative int, got {self.episodes!r}"
            )


def skill_plans(collect_cfg: DictConfig) -> list[SkillPlan]:
    """The per-skill plan of a ``collect`` preset (``episodes`` and ``scenes`` per skill)."""
    episodes = dict(collect_cfg.episodes)
    scenes = dict(collect_cfg.scenes)
    unknown = sorted(set(episodes) - set(TASKS))
    if unknown:
        raise ValueError(
            f"collect.episodes has an unknown skill {unknown}; expected a subset of {list(TASKS)}"
        )
    missing = sorted(set(episodes) - set(scenes))
    if missing:
        raise ValueError(f"collect.scenes needs a scene preset for {missing}")
    return [SkillPlan(t, str(scenes[t]), int(episodes[t])) for t in TASKS if t in episodes]


@dataclass
class CollectionState:
    """What the dataset folder remembers about its collection (``meta/upp_collection.json``)."""

    rejected: dict[str, list[int]] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def load(cls, root: Path) -> CollectionState:
        path = root / STATE_FILE
        if not path.exists():
            return cls()
        try:
            raw = json.loads(path.read_text(encoding="utf-8"))
            return cls(
                {k: [int(s) for s in v] for k, v in raw["rejected"].items()}, dict(raw.get("settings", {}))
            )
        except (ValueError, KeyError, TypeError) as err:
            raise ValueError(f"{path}: not a valid collection state file ({err})") from err

    def adopt(self, settings: dict[str, Any], root: Path) -> None:
        """Take ``settings`` for this run; resuming with other scene, env or expert settings than
        the dataset was collected with would mix two distributions, so it is refused."""
        if self.settings:
            changed = sorted(k for k in RESUME_KEYS if self.settings.get(k) != settings.get(k))
            if changed:
                raise ValueError(
                    f"{root} was collected with other {changed} settings than this run; collect into "
                    f"a new output_dir (or restore the settings recorded in {root / STATE_FILE})"
                )
        self.settings = settings

    def save(self, root: Path) -> None:
        text = json.dumps({"rejected": self.rejected, "settings": self.settings}, indent=2, sort_keys=True)
        atomic_write_text(root / STATE_FILE, text)


def _settings(cfg: DictConfig) -> dict[str, Any]:
    """What defines the dataset's distribution (compared on resume), plus the episode counts.
    ``takeover`` only when a policy drives first (datasets without one record none)."""
    from upp.sim.env import ENV_VERSION

    settings = {
        "env_version": ENV_VERSION,
        "scenes": OmegaConf.to_container(cfg.collect.scenes, resolve=True),
        "episodes": OmegaConf.to_container(cfg.collect.episodes, resolve=True),
        "seed_offset": int(cfg.seed_offset),
        "env": OmegaConf.to_container(cfg.env, resolve=True),
        "expert": OmegaConf.to_container(cfg.expert, resolve=True),
    }
    takeover = _takeover(cfg)
    if takeover.enabled:
        settings["takeover"] = dataclasses.asdict(takeover)
    return settings


def _takeover(cfg: DictConfig) -> Any:
    from upp.collect.takeover import TakeoverConfig

    node = cfg.get("takeover")
    return (
        TakeoverConfig(**OmegaConf.to_container(node, resolve=True)) if node is not None else TakeoverConfig()
    )


# ----------------------------------------------------------------------------------- workers
_WORKER: dict[str, Any] = {}


def _init_worker(
    env_config: Any,
    expert_config: Any,
    takeover: Any = None,
    parent_pid: int | None = None,
    guard: Any = None,
) -> None:
    """Per-process setup: in a worker process, exit with the parent ``parent_pid`` (even when it is
    killed); headless rendering, one env per scene preset (built lazily) and, for a takeover
    collection, the policy (one torch thread: the workers share the cores)."""
    if parent_pid is not None:
        die_with_parent(parent_pid)
    os.environ.setdefault("MUJOCO_GL", "egl")
    lead_in = None
    if takeover is not None and takeover.enabled:
        import torch

        from upp.collect.takeover import PolicyLeadIn

        torch.set_num_threads(1)
        hw = (int(env_config.image_height_px), int(env_config.image_width_px))
        lead_in = PolicyLeadIn(takeover, hw, guard=guard)
    _WORKER.update(
        env_config=env_config, expert_config=expert_config, envs={}, takeover=takeover, lead_in=lead_in
    )


def _run_episode(task: str, scene: str, seed: int) -> Any:
    """Run the expert on scene ``seed`` of preset ``scene``; frames are dropped unless it succeeded."""
    from upp.sim.env import PushEnv
    from upp.sim.experts.rollout import run_expert_episode

    envs = _WORKER["envs"]
    if scene not in envs:
        envs[scene] = PushEnv(replace(_WORKER["env_config"], scene=scene, scene_split="train"))
    lead_in = _WORKER["lead_in"]
    drive = None
    if lead_in is not None:
        steps = _WORKER["takeover"].lead_in_steps(seed, task)
        drive = functools.partial(lead_in, steps=steps)
    episode = run_expert_episode(
        envs[scene], seed, config=_WORKER["expert_config"], record=True, lead_in=drive
    )
    if episode.task != task:
        raise RuntimeError(f"scene preset {scene!r} produced a {episode.task} task, expected {task}")
    if not episode.success:
        episode.frames = None
    return episode


class _InlineExecutor(cf.Executor):
    """``workers: 0``: run episodes in this process (debugging, tests)."""

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as err:  # handed to the caller through the future
            future.set_exception(err)
        return future


# ----------------------------------------------------------------------------------- collect
def _seed_stream(offset: int, skip: set[int]) -> Iterator[int]:
    """Training scene seeds from ``offset`` up, without those in ``skip``."""
    seed = offset
    while True:
        if seed not in skip:
            yield seed
        seed += 1


def _dataset_size_mb(root: Path) -> float:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 2**20


def collect(cfg: DictConfig) -> dict[str, Any]:
    """Collect expert demonstrations as configured (``conf/collect.yaml``) and return a summary:
    ``root``, per-skill ``episodes`` (in the dataset), ``kept`` and ``rejected`` (this run),
    ``frames``, ``size_mb``, ``wall_time_s`` and ``episodes_per_min``."""
    from upp.data.episode import Episode, push_features
    from upp.data.writer import LeRobotWriter

    workers = validate.integer("workers", cfg.workers, 0)  # 0: in this process
    warn_oversubscription("workers", workers)
    validate.integer("seed_offset", cfg.seed_offset, 0)
    max_factor = validate.number("max_attempts_factor", cfg.max_attempts_factor, 1.0)
    env_config = instantiate(cfg.env)
    expert_config = instantiate(cfg.expert)
    video = instantiate(cfg.video)
    plans = skill_plans(cfg.collect)
    root = Path(str(cfg.output_dir)).expanduser()
    if not root.is_absolute():
        raise ValueError(f"output_dir must be an absolute path (Hydra changes the cwd), got {root}")

    hw = (int(env_config.image_height_px), int(env_config.image_width_px))
    features = push_features(table_hw=hw, wrist_hw=hw, prompt_image_size=env_config.image_size)
    t0 = time.perf_counter()
    writer = LeRobotWriter(
        root, features, fps=round(env_config.control_hz), robot_type=str(cfg.robot_type), video=video
    )
    try:
        state = CollectionState.load(root)
        state.adopt(_settings(cfg), root)
        summary = _collect_into(
            writer, state, root, plans, cfg, env_config, expert_config, workers, max_factor, Episode
        )
    finally:
        writer.close()
    wall = time.perf_counter() - t0
    kept = sum(summary["kept"].values())
    summary.update(
        root=str(root),
        size_mb=_dataset_size_mb(root),
        wall_time_s=wall,
        episodes_per_min=60.0 * kept / wall if wall > 0 else 0.0,
    )
    log.info("collection summary: %s", json.dumps(summary, sort_keys=True))
    return summary


def _collect_into(
    writer: Any,
    state: CollectionState,
    root: Path,
    plans: list[SkillPlan],
    cfg: DictConfig,
    env_config: Any,
    expert_config: Any,
    workers: int,
    max_factor: float,
    episode_cls: Any,
) -> dict[str, Any]:
    offset = int(cfg.seed_offset)
    have = {p.task: len(writer.recorded_seeds(p.task)) for p in plans}
    need = {p.task: max(p.episodes - have[p.task], 0) for p in plans}
    kept = dict.fromkeys(have, 0)
    rejected = dict.fromkeys(have, 0)
    submitted = dict.fromkeys(have, 0)
    budget = {p.task: int(need[p.task] * max_factor) + 1 for p in plans}
    streams = {
        p.task: _seed_stream(offset, set(writer.recorded_seeds(p.task)) | set(state.rejected.get(p.task, [])))
        for p in plans
    }
    by_task = {p.task: p for p in plans}

    def open_tasks() -> list[str]:
        """Skills that still need episodes and have attempts left, in TASKS order."""
        return [t for t in by_task if kept[t] + inflight[t] < need[t] and submitted[t] < budget[t]]

    inflight = dict.fromkeys(have, 0)
    takeover = _takeover(cfg)
    guard = instantiate(cfg.guard) if cfg.get("guard") is not None else None  # the policy's commands
    if workers == 0:
        _init_worker(env_config, expert_config, takeover, guard=guard)
        executor: cf.Executor = _InlineExecutor()
    else:
        executor = cf.ProcessPoolExecutor(
            workers,
            mp_context=mp.get_context("spawn"),
            initializer=_init_worker,
            initargs=(env_config, expert_config, takeover, os.getpid(), guard),
        )
    pending: deque[tuple[str, int, cf.Future]] = deque()
    window = max(1, 2 * workers)
    bar = tqdm(total=sum(need.values()), desc="collect", unit="ep", disable=not bool(cfg.progress))
    try:
        turn = 0
        while True:
            while len(pending) < window:
                tasks = open_tasks()
                if not tasks:
                    break
                task = tasks[turn % len(tasks)]
                turn += 1
                seed = next(streams[task])
                pending.append((task, seed, executor.submit(_run_episode, task, by_task[task].scene, seed)))
                submitted[task] += 1
                inflight[task] += 1
            if not pending:
                break
            task, seed, future = pending.popleft()
            episode = future.result()
            inflight[task] -= 1
            if kept[task] >= need[task]:
                continue  # the skill filled up while this one was in flight
            if episode.success:
                frames = episode.frames
                writer.add_episode(
                    episode_cls.push(
                        episode.prompt,
                        table=frames[keys.IMAGE_TABLE],
                        wrist=frames[keys.IMAGE_WRIST],
                        state=frames[keys.STATE],
                        action=frames[keys.ACTION],
                        env_state=frames[keys.ENV_STATE],
                        scene_seed=seed,
                        metadata={
                            **({"lead_in_steps": episode.lead_in_steps} if takeover.enabled else {}),
                            "scene": by_task[task].scene,
                            "expert_length": episode.length,
                            "others_moved_m": round(episode.others_moved_m, 5),
                            "errors": json.dumps({k: round(v, 5) for k, v in episode.errors.items()}),
                        },
                    )
                )
                kept[task] += 1
                bar.update(1)
            else:
                rejected[task] += 1
                state.rejected.setdefault(task, []).append(seed)
                state.save(root)
            bar.set_postfix(
                {t[:4]: f"{have[t] + kept[t]}/{by_task[t].episodes} r{rejected[t]}" for t in by_task}
            )
    except BaseException:
        for _, _, future in pending:
            future.cancel()
        raise
    finally:
        bar.close()
        executor.shutdown(wait=True, cancel_futures=True)
        state.save(root)
    short = {t: need[t] - kept[t] for t in by_task if kept[t] < need[t]}
    if short:
        log.warning(
            "attempt budget (max_attempts_factor=%s) ran out; missing episodes: %s", max_factor, short
        )
    return {
        "episodes": {t: have[t] + kept[t] for t in by_task},
        "kept": kept,
        "rejected": rejected,
        "missing": short,
        "frames": int(writer.num_frames),
    }
