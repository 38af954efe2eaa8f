"""What the cleaning loop perceives and the two primitives it executes.

- :func:`observe`: the table image, segmentation and depth now; the detections of the objects
  still on the table (label, top-face centre projected to a pixel, planar pose); the top-down
  height and label maps for the graspability.
- :class:`Pusher` / :func:`run_group`: ``Group(t1, t2)`` runs the pushing policy (any policy
  :func:`upp.runtime.loading.load_policy_file` loads; the shipped ``cpu_tf2`` by default) with a
  grouping prompt u1 = point(t1), u2 = point(t2) on the current image, through the runtime's
  receding-horizon controller and motion guard, until the grouping predicate holds or the time
  bound passes.
- :func:`run_grasp`: ``Grasp(t)`` runs the multi-object Fast Graspability on the height map, keeps
  the candidates that contain t, and executes the best one; physics decides what is delivered.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from upp import keys
from upp.camera import PinholeCamera
from upp.clean.env import CleanEnv
from upp.clean.graspability import GraspCandidate, GraspEvaluator, TopGrid, candidates_for_target
from upp.clean.heightmap import top_down_maps
from upp.clean.plan import PlanContext
from upp.clean.planners import Detection
from upp.prompt import Prompt
from upp.runtime.controller import env_tensor
from upp.runtime.guard import GuardConfig
from upp.runtime.loading import LoadedPolicy

MIN_VISIBLE_PX = 12
"""An object showing fewer pixels is not detected (PushEnv's prompt sampler needs as many)."""
LABEL_SEARCH_PX = 6
"""A plan point off every object maps to the object within this many pixels, if any."""


@dataclass
class Observation:
    """One look at the table (see the module docstring)."""

    image: np.ndarray  # (H, W, 3) uint8
    segmentation: np.ndarray  # (H, W) int16, -1 no object
    detections: list[Detection]
    height_m: np.ndarray  # (n_x, n_y) float32
    labels: np.ndarray  # (n_x, n_y) int16
    context: PlanContext

    @property
    def remaining(self) -> list[int]:
        return [d.label for d in self.detections]


def _centroid_px(
    cam: PinholeCamera, seg: np.ndarray, label: int, pose: np.ndarray, top_z_m: float
) -> tuple[float, float]:
    """The object's top-face centre projected to a pixel; when that pixel does not show the
    object (occluded, or off the image), the object's visible pixel nearest to it."""
    u = cam.project(np.array([pose[0], pose[1], top_z_m]))
    if label_at(seg, (u[0], u[1]), search_px=0) == label:
        return float(u[0]), float(u[1])
    rows, cols = np.nonzero(seg == label)
    k = int(np.argmin((cols + 0.5 - u[0]) ** 2 + (rows + 0.5 - u[1]) ** 2))
    return float(cols[k] + 0.5), float(rows[k] + 0.5)


def observe(env: CleanEnv, grid: TopGrid, point_format: str = "pixel") -> Observation:
    """The observation of the cleaning loop after a primitive (the gripper at home)."""
    image = env.table_image()
    depth, seg = env.depth_and_segmentation()
    height, labels = top_down_maps(depth, seg, env.table_camera, grid)
    cam = env.table_camera
    poses = env.object_poses()
    tops = env.object_top_heights()
    dets = []
    for i in np.flatnonzero(env.on_table()):
        n_px = int(np.count_nonzero(seg == i))
        if n_px < MIN_VISIBLE_PX:
            continue
        dets.append(
            Detection(
                int(i),
                _centroid_px(cam, seg, int(i), poses[i], tops[i]),
                tuple(float(v) for v in poses[i]),
                n_px,
            )
        )
    (x0, x1), (y0, y1) = env.config.table_x_m, env.config.table_y_m

    def on_table(p: tuple[float, float]) -> bool:
        try:
            x, y = cam.pixel_to_table(np.asarray(p, dtype=np.float64))
        except ValueError:
            return False
        return bool(x0 <= x <= x1 and y0 <= y <= y1)

    return Observation(
        image, seg, dets, height, labels, PlanContext(cam.image_size, on_table, None, point_format)
    )


def label_at(
    segmentation: np.ndarray, point_px: tuple[float, float], search_px: int = LABEL_SEARCH_PX
) -> int | None:
    """The object at a plan point, else the nearest one within ``search_px``, else None."""
    h, w = segmentation.shape
    col, row = int(np.floor(point_px[0])), int(np.floor(point_px[1]))
    if 0 <= row < h and 0 <= col < w and segmentation[row, col] >= 0:
        return int(segmentation[row, col])
    r = search_px
    if r <= 0:
        return None
    rows, cols = np.mgrid[max(0, row - r) : min(h, row + r + 1), max(0, col - r) : min(w, col + r + 1)]
    window = segmentation[rows, cols]
    hit = window >= 0
    if not hit.any():
        return None
    d2 = (rows - row) ** 2 + (cols - col) ** 2
    d2 = np.where(hit, d2, np.iinfo(np.int64).max)
    k = np.unravel_index(np.argmin(d2), d2.shape)
    return int(window[k]) if d2[k] <= r * r else None


class GroupNoise:
    """Seeds of the Groups' sampling noise: the k-th Group of the episode of scene ``seed`` draws
    ``(noise_seed, seed, k)``, whatever ran before it, so that an episode's outcome does not depend on
    the episodes before it (a resumed run reproduces an uninterrupted one, and two conditions meet the
    same noise on the same scene until their plans differ)."""

    def __init__(self) -> None:
        self.episode_seed = 0
        self.k = 0

    def begin_episode(self, seed: int) -> None:
        self.episode_seed, self.k = int(seed), 0

    def next_seed(self, noise_seed: int, salt: int) -> int:
        seq = np.random.SeedSequence([int(noise_seed), self.episode_seed, self.k, salt])
        self.k += 1
        return int(seq.generate_state(1)[0])


class Pusher:
    """The pushing policy behind the runtime's controller and motion guard, one command stream."""

    def __init__(
        self, policy: LoadedPolicy, guard: GuardConfig | None = None, noise_seed: int | None = 0
    ) -> None:
        if policy.conditioning != "prompt":
            raise ValueError(
                f"Group needs a prompt-conditioned policy, got conditioning={policy.conditioning!r}"
            )
        self.policy = policy
        self.controller = policy.controller(1, "cpu", guard or GuardConfig())
        self.noise_seed = noise_seed
        self._streams = GroupNoise()
        self.needs_images = any(k in keys.CAMERAS for k in policy.observation_keys)

    def begin_episode(self, seed: int) -> None:
        """A new cleaning episode (scene ``seed``): its Groups draw the streams of that episode."""
        self._streams.begin_episode(seed)

    def reset(self, prompt: Prompt, env: CleanEnv) -> None:
        """A new Group on ``env`` (its task already resolved from ``prompt``)."""
        goal = {keys.GOAL: env_tensor(keys.GOAL, prompt.goal_vector().astype(np.float32))}
        seed = None if self.noise_seed is None else self._streams.next_seed(self.noise_seed, 0x9A5)
        self.controller.reset(0, goal, noise_seed=seed)

    def guard_report(self) -> dict[str, int]:
        return self.controller.guard_report(0)

    def act(self, env: CleanEnv) -> np.ndarray:
        obs: dict[str, Any] = (
            env.observe_at(self.policy.image_hw)
            if self.needs_images
            else {keys.STATE: env.ee_pose().astype(np.float32)}
        )
        table = env.on_table()
        obs[keys.ENV_STATE] = keys.env_state_vector(env.object_poses()[table])
        tensors = {
            k: env_tensor(k, np.asarray(obs[k])[None])
            for k in (*self.controller.observation_keys, keys.STATE)
        }
        return self.controller.act(tensors)[0].numpy()


class ExpertPusher:
    """The scripted grouping expert (``upp.sim.experts``, the teleoperator's stand-in that made
    the training data) in the Pusher's place: what the loop achieves with a good grouper. It reads
    the true state; its prompt is the same as the policy's."""

    def __init__(self, noise_seed: int = 0) -> None:
        self.noise_seed = int(noise_seed)
        self._streams = GroupNoise()
        self.controller = None
        self._expert = None

    def begin_episode(self, seed: int) -> None:
        """As :meth:`Pusher.begin_episode`."""
        self._streams.begin_episode(seed)

    def reset(self, prompt: Prompt, env: CleanEnv) -> None:
        from upp.sim.experts import make_expert
        from upp.sim.experts.rollout import planar_state

        rng = np.random.default_rng(self._streams.next_seed(self.noise_seed, 0x6E0))
        self._expert = make_expert("grouping", env.config, rng=rng)
        self._expert.reset(planar_state(env, env.ee_pose(), env.object_poses()), env.task)

    def act(self, env: CleanEnv) -> np.ndarray:
        from upp.sim.experts.rollout import planar_state

        return self._expert.act(planar_state(env, env.ee_pose(), env.object_poses()))

    def guard_report(self) -> dict[str, int]:
        return {}


def run_group(
    env: CleanEnv,
    pusher: Pusher | ExpertPusher,
    u1: tuple[float, float],
    u2: tuple[float, float],
    max_ticks: int,
    on_tick: Callable[[Prompt], None] | None = None,
) -> dict[str, Any]:
    """``Group``: push the object at u1 to the one at u2 with the policy. A record: success (the
    grouping predicate), ticks, the final errors, or why it could not start."""
    prompt = Prompt("grouping", u1, u2, env.config.image_size)
    try:
        task = env.begin_group(prompt, max_ticks)
    except ValueError as err:
        return {"success": False, "ticks": 0, "failure": f"prompt: {err}"}
    pusher.reset(prompt, env)
    info: dict[str, Any] = {"success": False, "failure": "", "errors": {}}
    ticks = 0
    while True:
        _, _, terminated, truncated, info = env.step_state(pusher.act(env))
        ticks += 1
        if on_tick is not None:
            on_tick(prompt)
        if terminated or truncated:
            break
    return {
        "success": bool(info["success"]),
        "ticks": ticks,
        "failure": info["failure"] or ("" if info["success"] else "timeout"),
        "source": task.source_index,
        "target": task.target_index,
        "errors": {k: float(v) for k, v in info["errors"].items()},
        "guard": pusher.guard_report(),
    }


def best_grasp(
    evaluator: GraspEvaluator,
    obs: Observation,
    target: int,
    candidates: list[GraspCandidate] | None = None,
) -> GraspCandidate | None:
    """The best multi-object candidate that contains ``target`` on the observation's maps
    (``candidates``: the evaluator's candidates on those maps, when already computed)."""
    if candidates is None:
        candidates = evaluator.evaluate(obs.height_m, obs.labels)
    cands = candidates_for_target(candidates, target)
    return cands[0] if cands else None


def run_grasp(
    env: CleanEnv,
    evaluator: GraspEvaluator,
    obs: Observation,
    target: int,
    on_candidate: Callable[[GraspCandidate | None], None] | None = None,
    candidates: list[GraspCandidate] | None = None,
) -> dict[str, Any]:
    """``Grasp``: the best candidate containing ``target``, executed. A record: whether a grasp
    was attempted, the candidate, the labels delivered. ``on_candidate`` sees the candidate before
    the motion and None after it (a video overlay); ``candidates`` as in :func:`best_grasp`."""
    cand = best_grasp(evaluator, obs, target, candidates)
    if cand is None:
        return {
            "attempted": False,
            "delivered": [],
            "failure": f"no grasp candidate contains object {target}",
        }
    if on_candidate is not None:
        on_candidate(cand)
    try:
        delivered = env.grasp_and_deliver(cand.x_m, cand.y_m, cand.yaw_rad, cand.opening_m)
    finally:
        if on_candidate is not None:
            on_candidate(None)
    return {
        "attempted": True,
        "candidate": cand.as_dict(),
        "delivered": [int(i) for i in np.flatnonzero(delivered)],
        "failure": "" if delivered.any() else "nothing delivered",
    }
