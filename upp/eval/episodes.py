"""One evaluation episode per reset: ``EvalEnv`` wraps a PushEnv for the rollout runner.

The runner tells each env slot which episode to run next through the ``next_episode`` attribute
(gymnasium vector envs set attributes per slot); on reset the wrapper builds that episode's scene
from the evaluation seed stream, adds the goal (prompt vector or goal image) to the observation,
and when the episode ends leaves a JSON-able record in ``last_record`` (with an mp4 of the table
camera, prompt drawn, when asked).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from upp import keys
from upp.prompt import GOAL_DIM

GoalImageFn = Callable[[Any, dict[str, Any]], np.ndarray]
"""(PushEnv after reset, reset info) -> goal image (H, W, 3) uint8 (see upp.sim.experts.goal_image)."""


@dataclass(frozen=True)
class EpisodeSpec:
    """Which episode to run: a scene preset (e.g. ``table1/grouping``), an evaluation seed, the
    prompt source (``human`` or ``vlm``), whether to record a video, and the suite row it counts
    for (``group``, default: the setting)."""

    setting: str
    seed: int
    prompt_kind: str = "human"
    record_video: bool = False
    group: str = ""

    def __post_init__(self) -> None:
        if self.prompt_kind not in ("human", "vlm"):
            raise ValueError(f"prompt_kind must be one of ['human', 'vlm'], got {self.prompt_kind!r}")


class EvalEnv(gym.Wrapper):
    """Runs ``next_episode`` at every reset and records the outcome.

    Args:
        env: the PushEnv.
        conditioning: ``prompt`` (adds ``GOAL``), ``goal_image`` (adds ``GOAL_IMAGE``) or ``none``.
        goal_image_fn: makes the goal image for ``goal_image`` conditioning.
        video_dir: where episode videos go.
    """

    def __init__(
        self,
        env: gym.Env,
        conditioning: str = "prompt",
        goal_image_fn: GoalImageFn | None = None,
        video_dir: str | Path | None = None,
    ) -> None:
        super().__init__(env)
        if conditioning not in ("prompt", "goal_image", "none"):
            raise ValueError(
                f"conditioning must be one of ['prompt', 'goal_image', 'none'], got {conditioning!r}"
            )
        if conditioning == "goal_image" and goal_image_fn is None:
            raise ValueError("goal_image conditioning needs a goal_image_fn")
        self.conditioning = conditioning
        self.goal_image_fn = goal_image_fn
        self.video_dir = Path(video_dir) if video_dir is not None else None
        spaces = dict(env.observation_space.spaces)
        spaces[keys.GOAL] = gym.spaces.Box(-1.0, 1.0, (GOAL_DIM,), np.float32)
        table = env.observation_space[keys.IMAGE_TABLE]
        spaces[keys.GOAL_IMAGE] = gym.spaces.Box(0, 255, table.shape, np.uint8)
        spaces[keys.ENV_STATE] = gym.spaces.Box(-np.inf, np.inf, (keys.ENV_STATE_DIM,), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)
        self.next_episode: EpisodeSpec | None = None
        self.last_record: dict[str, Any] | None = None
        self._episode: EpisodeSpec | None = None
        self._goal: dict[str, np.ndarray] = {}
        self._video: Any = None  # upp.viz.EpisodeVideoWriter while recording
        self._finger_px: list[np.ndarray] = []  # (2, 2) left/right fingertip pixels per tick
        self._done = False
        self._ticks = 0
        self._last: dict[str, np.ndarray] = {}
        self._last_info: dict[str, Any] = {}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        from upp.sim.scenes import scene_sampler

        spec = self.next_episode
        if spec is None:
            # Nothing left for this slot: it idles (holding its final state) until the others end.
            if not self._last:
                raise RuntimeError("EvalEnv.reset needs next_episode to be set to an EpisodeSpec")
            self._done, self.last_record = True, None
            return self._last, self._public(self._last_info)
        self._episode, self._ticks = spec, 0
        try:
            scene = scene_sampler(spec.setting, split="eval").sample(spec.seed)
            obs, info = self.env.reset(
                seed=spec.seed, options={"scene": scene, "prompt_kind": spec.prompt_kind}
            )
        except Exception as err:  # one bad episode is recorded, never the end of the suite
            self._close_video(keep=False)
            self._done, self.last_record = True, self._error_record(err, "reset")
            return self._last or self._blank(), {"success": False}
        self._done, self.last_record = False, None
        table = obs[keys.IMAGE_TABLE]
        self._goal = {
            keys.GOAL: info["prompt"].goal_vector(),
            keys.GOAL_IMAGE: (
                self.goal_image_fn(self.env.unwrapped, info)
                if self.conditioning == "goal_image"
                else np.zeros_like(table)
            ),
        }
        self._prompt = info["prompt"]
        self._close_video(keep=False)
        if spec.record_video and self.video_dir is not None:
            from upp.viz import EpisodeVideoWriter

            name = f"{spec.setting.replace('/', '_')}_seed{spec.seed}.mp4"
            self._video = EpisodeVideoWriter(self.video_dir / name, fps=self.env.unwrapped.config.control_hz)
            self._finger_px = []
            self._add_frame(obs)
        self._last, self._last_info = self._augment(obs, info), info
        return self._last, self._public(info)

    def _augment(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> dict[str, np.ndarray]:
        """The env's observation plus the goal and the true object poses (for low-dim policies)."""
        return {**obs, **self._goal, keys.ENV_STATE: keys.env_state_vector(info["object_poses"])}

    def _add_frame(self, obs: dict[str, np.ndarray]) -> None:
        from upp.viz import compose_frame

        env = self.env.unwrapped
        self._finger_px.append(env.table_camera.project(env.fingertip_positions()))  # (2, 2)
        paths = np.stack(self._finger_px, axis=1)  # (2, T, 2)
        frame = compose_frame(
            obs[keys.IMAGE_TABLE], obs[keys.IMAGE_WRIST], self._prompt, (paths[0], paths[1])
        )
        self._video.add(frame)

    def _close_video(self, keep: bool) -> str | None:
        video, self._video = self._video, None
        if video is None:
            return None
        if keep:
            return str(video.close())
        video.abort()
        return None

    def step(self, action: np.ndarray):
        if self._done:
            # An idle slot (its episode ended, nothing left to run) while other slots go on: the
            # PushEnv refuses steps after an episode ends, so hold the final observation.
            return self._last, 0.0, False, False, self._public(self._last_info)
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        except Exception as err:  # recorded as this episode's error; the suite goes on
            self._done, self.last_record = True, self._error_record(err, f"step {self._ticks}")
            self._close_video(keep=False)
            return self._last, 0.0, True, False, {"success": False}
        self._ticks += 1
        if self._video is not None:
            self._add_frame(obs)
        if terminated or truncated:
            self._done = True
            self.last_record = self._record(info, truncated)
        self._last, self._last_info = self._augment(obs, info), info
        return self._last, reward, terminated, truncated, self._public(info)

    @staticmethod
    def _public(info: dict[str, Any]) -> dict[str, Any]:
        # Vector envs stack infos across slots, which fails for per-object arrays of different
        # sizes; the full info stays here, the runner reads ``last_record``.
        return {"success": bool(info.get("success", False))}

    def _blank(self) -> dict[str, np.ndarray]:
        """An all-zero observation (a slot whose very first episode failed at reset)."""
        return {k: np.zeros(sp.shape, sp.dtype) for k, sp in self.observation_space.spaces.items()}

    def _error_record(self, err: Exception, where: str) -> dict[str, Any]:
        """The record of an episode that raised: a failure with the reason, no outcome."""
        assert self._episode is not None
        message = f"{type(err).__name__} at {where}: {err}"
        logging.getLogger(__name__).warning(
            "episode %s seed %d: %s", self._episode.setting, self._episode.seed, message
        )
        return {
            **asdict(self._episode),
            "task": self._episode.setting.rsplit("/", 1)[-1],
            "success": False,
            "failure": "error",
            "error": message,
            "errors": {},
            "length": self._ticks,
            "video": None,
        }

    def _record(self, info: dict[str, Any], truncated: bool) -> dict[str, Any]:
        assert self._episode is not None
        p = self._prompt
        record: dict[str, Any] = {
            **asdict(self._episode),
            "task": p.task,
            "prompt": {
                "u1_px": list(map(float, p.u1)),
                "u2_px": list(map(float, p.u2)),
                "image_size": list(p.image_size),
            },
            "success": bool(info["success"]),
            "failure": str(info.get("failure", ""))
            or ("timeout" if truncated and not info["success"] else ""),
            "errors": {k: float(v) for k, v in info["errors"].items()},
            "length": self._ticks,
            "video": self._close_video(keep=True),
        }
        return record

    def close(self) -> None:
        self._close_video(keep=False)
        super().close()
