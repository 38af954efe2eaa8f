"""Policy takeover: recovery demonstrations from the states a learned policy visits (DAgger-style).

Behaviour cloning only sees the expert's own states; in closed loop a policy drifts off them and
has never been shown how to recover (the compounding-error problem of Ross et al., 2011, DAgger).
With a scripted expert the fix is cheap: a trained policy drives the first ``k`` control steps of
an episode (``k`` drawn per scene), then the expert takes over from wherever the policy left the
scene, re-planning from the current state, and only the expert's part is recorded. Aggregated with
the original demonstrations (``data.extra_roots``), these episodes start in the policy's own
state distribution and show the way back to the goal.

``upp-collect takeover.checkpoint=PATH`` runs it (``conf/collect.yaml``); the policy runs in every
collection worker on CPU, through the same chunking agent as ``upp-eval``.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from upp import keys
from upp.runtime.controller import env_tensor
from upp.runtime.guard import GuardConfig

LeadInResult = tuple[dict[str, np.ndarray], dict[str, Any], bool]
"""(observation, info, ended): the env's state when the expert takes over; ``ended`` if the episode
terminated or was truncated while the policy drove."""


@dataclass(frozen=True)
class TakeoverConfig:
    """Who drives before the expert, and for how long.

    Args:
        checkpoint: a ``.ckpt`` from upp-train or a ``.pt`` from upp-export, or a shipped policy's
            name (:mod:`upp.weights`) (None: no takeover).
        min_steps, max_steps: the policy drives ``k ~ U{min_steps..max_steps}`` control steps.
        use_ema: evaluate the checkpoint's EMA weights (as upp-eval does).
    """

    checkpoint: str | None = None
    min_steps: int = 10
    max_steps: int = 120
    use_ema: bool = True

    def __post_init__(self) -> None:
        if not 0 <= self.min_steps <= self.max_steps:
            raise ValueError(
                f"takeover needs 0 <= min_steps <= max_steps, got min_steps={self.min_steps}, "
                f"max_steps={self.max_steps}"
            )

    @property
    def enabled(self) -> bool:
        return self.checkpoint is not None

    def lead_in_steps(self, scene_seed: int, task: str) -> int:
        """The scene's ``k``: reproducible, independent of the scene's and the expert's generators."""
        seq = np.random.SeedSequence([int(scene_seed), zlib.crc32(f"takeover/{task}".encode())])
        return int(np.random.default_rng(seq).integers(self.min_steps, self.max_steps + 1))


class PolicyLeadIn:
    """Drives a ``PushEnv`` with a trained policy for a given number of control steps.

    Args:
        config: the checkpoint and step range.
        env_image_hw: the collection env's camera size; a policy that reads images must have been
            trained at it (prompt pixels and images would not match otherwise).
        device: where the policy runs.
        guard: the motion guard's limits for the policy's commands (``conf/guard``; None: defaults).
    """

    def __init__(
        self,
        config: TakeoverConfig,
        env_image_hw: tuple[int, int],
        device: str = "cpu",
        guard: GuardConfig | None = None,
    ) -> None:
        from upp.runtime.loading import load_policy_file

        if not config.enabled:
            raise ValueError("PolicyLeadIn needs takeover.checkpoint (a .ckpt or an exported .pt)")
        self.config = config
        self.policy = load_policy_file(str(config.checkpoint), device, config.use_ema)
        reads_images = any(k in keys.CAMERAS for k in self.policy.observation_keys)
        if reads_images and tuple(self.policy.image_hw) != tuple(env_image_hw):
            raise ValueError(
                f"takeover policy {config.checkpoint!r} reads {self.policy.image_hw} images but the "
                f"collection env renders {tuple(env_image_hw)}; collect at the policy's resolution"
            )
        self.controller = self.policy.controller(1, device, guard if guard is not None else GuardConfig())

    def _goal(self, env: Any, info: dict[str, Any]) -> dict[str, np.ndarray]:
        if self.policy.conditioning == "prompt":
            return {keys.GOAL: info["prompt"].goal_vector()}
        if self.policy.conditioning == "goal_image":
            from upp.sim.experts.goal_image import expert_goal_image

            return {keys.GOAL_IMAGE: expert_goal_image(env, info)}
        return {}

    def __call__(
        self, env: Any, obs: dict[str, np.ndarray], info: dict[str, Any], steps: int
    ) -> LeadInResult:
        """Run the policy for ``steps`` control steps from ``(obs, info)`` (just after ``env.reset``)."""
        self.controller.reset(0, {k: env_tensor(k, v) for k, v in self._goal(env, info).items()})
        for _ in range(int(steps)):
            full = {**obs, keys.ENV_STATE: keys.env_state_vector(info["object_poses"])}
            wanted = (*self.policy.observation_keys, keys.STATE)
            action = self.controller.act({k: env_tensor(k, np.asarray(full[k]))[None] for k in wanted})[
                0
            ].numpy()
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                return obs, info, True
        return obs, info, False
