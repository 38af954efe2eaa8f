"""One table-cleaning episode: plan, execute Group / Grasp, observe, (re)plan, until the table is clear.

Open loop (the paper): one plan from the first image, its steps executed in order with the first
image's points; a step whose target has gone (picked along with another) is dropped; nothing is
retried. Closed loop (beyond the paper): after every primitive the table is observed again and the
remaining objects are replanned; a failed Group or Grasp may come back in the new plan, at most
``max_retries`` more times (then the pair is no longer grouped, the object no longer grasped). With
``retry_swaps_roles`` a retried Group pushes the other object of the pair toward the first (the
prompt's two points exchanged): a push that failed one way is not repeated as it was. With
``ready_by_grasp`` a pair counts as ready (grasped, not pushed) also when the grasp evaluator
already has a candidate spanning both, not only when the grouping predicate holds.
The grasp-only baseline replaces every plan by single grasps (no Group).

Plan ids are the planner's; each step's targets are mapped to objects through the segmentation at
the plan's points (as a robot would with a VLM's points), on the image the plan was made from.
The episode succeeds when every object has ended in the container.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np

from upp.clean.env import CleanEnv
from upp.clean.graspability import GraspCandidate, GraspEvaluator, JawGeometry, TopGrid
from upp.clean.overlay import cleaning_frame, jaw_line_px
from upp.clean.plan import Plan, PlanError
from upp.clean.planners import Planner, PlannerInput, grasp_only
from upp.clean.primitives import ExpertPusher, Observation, Pusher, label_at, observe, run_grasp, run_group
from upp.clean.scene import CleaningSampler
from upp.prompt import Prompt
from upp.sim.spec import SceneSpec
from upp.viz import EpisodeVideoWriter

LOOPS = ("closed", "open")


@dataclass(frozen=True)
class EpisodeConfig:
    """How an episode runs: ``loop`` (closed / open), ``grasp_only`` (the no-Group baseline),
    ``max_primitives`` (the episode's budget of Group + Grasp executions), ``max_retries`` (closed
    loop: repeats of a failed step), ``retry_swaps_roles`` (closed loop: each retry of a Group
    exchanges which object is pushed and which is the target), ``ready_by_grasp`` (a pair that one
    grasp candidate spans is grasped, not pushed), ``group_max_ticks`` (a Group's time bound, 10 Hz ticks), the
    height-map grid (``grid_x_m``, ``grid_y_m``, ``grid_res_m``) and the planner's point format."""

    loop: str = "closed"
    grasp_only: bool = False
    max_primitives: int = 12
    max_retries: int = 1
    retry_swaps_roles: bool = False
    ready_by_grasp: bool = False
    group_max_ticks: int = 300
    grid_x_m: tuple[float, float] = (0.10, 0.50)
    grid_y_m: tuple[float, float] = (-0.36, 0.33)
    grid_res_m: float = 0.0025
    point_format: str = "pixel"

    def __post_init__(self) -> None:
        if self.loop not in LOOPS:
            raise ValueError(f"loop must be one of {list(LOOPS)}, got {self.loop!r}")
        for name in ("max_primitives", "group_max_ticks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if (
            isinstance(self.max_retries, bool)
            or not isinstance(self.max_retries, int)
            or self.max_retries < 0
        ):
            raise ValueError(f"max_retries must be an integer >= 0, got {self.max_retries!r}")

    @property
    def grid(self) -> TopGrid:
        return TopGrid.covering(tuple(self.grid_x_m), tuple(self.grid_y_m), self.grid_res_m)


class _Video:
    """Frames of one episode, drawn with the current plan and status."""

    def __init__(self, env: CleanEnv, writer: EpisodeVideoWriter | None) -> None:
        self.env, self.writer = env, writer
        self.plan: Plan | None = None
        self.status = ""
        self.prompt: Prompt | None = None
        self.grasp_px: tuple[np.ndarray, np.ndarray] | None = None

    def frame(self) -> None:
        if self.writer is not None:
            img = cleaning_frame(self.env.table_image(), self.plan, self.status, self.prompt, self.grasp_px)
            self.writer.add(img)


class CleaningEpisode:
    """Runs episodes of one condition (planner, loop, baseline) in one env."""

    def __init__(
        self,
        env: CleanEnv,
        planner: Planner,
        pusher: Pusher | ExpertPusher | None,
        config: EpisodeConfig,
        sampler: CleaningSampler | None = None,
    ) -> None:
        if pusher is None and not config.grasp_only:
            raise ValueError("Group needs a pushing policy: pass a Pusher, or run the grasp_only baseline")
        self.env, self.planner, self.pusher, self.config = env, planner, pusher, config
        self.grid = config.grid
        # The evaluation's jaw is the rig's: its stroke and fingertip height come from the env's config.
        jaw = JawGeometry(stroke_m=env.clean.stroke_m, tip_level_m=env.clean.grasp_tip_z_m)
        self.evaluator = GraspEvaluator(self.grid, jaw=jaw)
        self.sampler = sampler or CleaningSampler(env.config)
        self._cands: tuple[Observation, list[GraspCandidate]] | None = None

    # -------------------------------------------------------------------------------- pieces
    def _observe(self) -> Observation:
        return observe(self.env, self.grid, self.config.point_format)

    def _candidates(self, obs: Observation) -> list[GraspCandidate]:
        """The grasp evaluator's candidates on ``obs`` (computed once per observation)."""
        if self._cands is None or self._cands[0] is not obs:
            self._cands = (obs, self.evaluator.evaluate(obs.height_m, obs.labels))
        return self._cands[1]

    def _plan(self, obs: Observation, forbidden: set[frozenset[int]], rng: np.random.Generator) -> Plan:
        graspable: set[frozenset[int]] = set()
        if self.config.ready_by_grasp and not self.config.grasp_only:
            for cand in self._candidates(obs):
                graspable.update(frozenset(p) for p in combinations(cand.labels, 2))
        inp = PlannerInput(
            obs.image, obs.segmentation, obs.detections, obs.context, forbidden, rng, graspable
        )
        plan = self.planner.plan(inp)
        return grasp_only(plan) if self.config.grasp_only else plan

    @staticmethod
    def _steps(plan: Plan, seg: np.ndarray) -> list[tuple[str, tuple[int | None, ...], tuple]]:
        """The plan's steps as (op, object labels, points) on the segmentation it was made from."""
        out = []
        for s in plan.steps:
            pts = tuple(plan.point(t) for t in s.targets)
            out.append((s.op, tuple(label_at(seg, p) for p in pts), pts))
        return out

    # --------------------------------------------------------------------------------- run
    def run(self, seed: int, video_path: str | None = None, scene: SceneSpec | None = None) -> dict[str, Any]:
        """One episode of scene ``seed`` (or of ``scene``, seeded by ``seed``); its record (JSON-able)."""
        env = self.env
        t0 = time.perf_counter()
        scene = scene if scene is not None else self.sampler.sample(seed)
        env.reset(seed=seed, options={"scene": scene})
        if self.pusher is not None:
            self.pusher.begin_episode(seed)
        writer = EpisodeVideoWriter(video_path) if video_path else None
        video = _Video(env, writer)
        env.frame_hook = video.frame if writer is not None else None
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC1EA]))
        record: dict[str, Any] = {"seed": int(seed), "n_objects": scene.n_objects, "steps": [], "plans": []}
        try:
            self._loop(record, video, rng)
        except PlanError as err:
            record["failure"] = f"planner: {err}"
        finally:
            env.frame_hook = None
            if writer is not None:
                if writer.n_frames:
                    writer.close()
                    record["video"] = str(writer.path)
                else:
                    writer.abort()
        delivered = env.delivered()
        steps = record["steps"]
        record.update(
            delivered=int(delivered.sum()),
            success=bool(delivered.all()),
            grasp_attempts=sum(1 for s in steps if s["op"] == "grasp" and s.get("attempted")),
            pushes=sum(1 for s in steps if s["op"] == "group" and s.get("ticks", 0) > 0),
            groups_succeeded=sum(1 for s in steps if s["op"] == "group" and s.get("success")),
            wall_s=time.perf_counter() - t0,
            sim_s=env.sim_time_s + 0.1 * sum(s.get("ticks", 0) for s in steps),
        )
        record.setdefault("failure", "" if record["success"] else "objects left")
        return record

    def _loop(self, record: dict[str, Any], video: _Video, rng: np.random.Generator) -> None:
        cfg = self.config
        attempts: Counter[tuple] = Counter()
        forbidden: set[frozenset[int]] = set()
        given_up: set[int] = set()
        obs = self._observe()
        plan = self._plan(obs, forbidden, rng)
        record["plans"].append(plan.to_json() | {"source": plan.source})
        pending = self._steps(plan, obs.segmentation)
        video.plan = plan
        for _ in range(cfg.max_primitives):
            remaining = set(obs.remaining) - given_up
            while pending and not all(t in remaining for t in pending[0][1]):
                op, labels, _ = pending.pop(0)
                record["steps"].append({"op": op, "labels": list(labels), "dropped": True})
            if not remaining or not pending:
                break
            op, labels, points = pending.pop(0)
            # A Group's tries count per pair, whichever object the plan pushes.
            key = (op, frozenset(labels)) if op == "group" else (op, labels)
            if op == "group" and cfg.retry_swaps_roles and attempts[key] % 2 == 1:
                labels, points = labels[::-1], points[::-1]
            attempts[key] += 1
            video.status = f"{op} {list(labels)} (try {attempts[key]})"
            step = self._execute(op, labels, points, obs, video)
            record["steps"].append({"op": op, "labels": list(labels), "try": attempts[key], **step})
            failed = not (step.get("success") or step.get("delivered"))
            obs = self._observe()
            if cfg.loop == "open":
                continue
            if failed and attempts[key] > cfg.max_retries:
                if op == "group":
                    forbidden.add(frozenset(labels))
                else:
                    given_up.add(labels[0])
            if not set(obs.remaining) - given_up:
                break
            plan = self._plan(obs, forbidden, rng)
            record["plans"].append(plan.to_json() | {"source": plan.source})
            pending = self._steps(plan, obs.segmentation)
            video.plan = plan
        else:
            record["failure"] = f"primitive budget of {cfg.max_primitives} spent"

    def _execute(
        self, op: str, labels: tuple, points: tuple, obs: Observation, video: _Video
    ) -> dict[str, Any]:
        env = self.env
        if op == "group":
            on_tick: Callable[[Prompt], None] | None = None
            if video.writer is not None:

                def on_tick(prompt: Prompt) -> None:
                    video.prompt = prompt
                    video.frame()

            try:
                return run_group(env, self.pusher, points[0], points[1], self.config.group_max_ticks, on_tick)
            finally:
                video.prompt = None
                env.go_home()

        def on_candidate(cand: GraspCandidate | None) -> None:
            video.grasp_px = None if cand is None else jaw_line_px(cand, env.table_camera)

        return run_grasp(env, self.evaluator, obs, labels[0], on_candidate, self._candidates(obs))
