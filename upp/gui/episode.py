"""One episode driven from the page: the policy's receding-horizon loop on the simulator, paced,
pausable, with every frame and the goal predicate's live error sent to the page as it happens.

The loop is upp-eval's (:mod:`upp.eval.rollout`) for one slot: the observation window and action
queue of a :class:`~upp.runtime.controller.RecedingHorizonController`, every command through the
motion guard, the episode's sampler noise from :func:`upp.eval.rollout.episode_noise_seed`, so a
page run of a scene is reproducible (the same prompt, settings and seed give the same episode).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from torch import Tensor

from upp import keys, validate
from upp.eval.episodes import EpisodeSpec
from upp.eval.rollout import episode_noise_seed
from upp.gui.display import JPEG, TABLE, WRIST, DisplayCameras, encode_frame
from upp.gui.recorder import EpisodeRecorder
from upp.runtime.controller import env_tensor
from upp.runtime.guard import GuardConfig
from upp.runtime.loading import LoadedPolicy
from upp.sim.env import PushEnv
from upp.viz import draw_prompt

CATCH_UP_TICKS = 5
"""A tick that ends late (a chunk was predicted, the machine is busy) is made up by the next ones
while the loop is at most this many ticks behind real time; further behind, real time restarts."""
Control = Callable[[bool], str | None]
"""``control(block)``: the operator's latest verb (``pause``, ``resume``, ``stop``; ``shutdown``
when the server stops) or None; with ``block`` it waits for one (while paused)."""
Send = Callable[[Any], None]
"""Sends a JSON-able dict or a binary frame to every page."""


@dataclass(frozen=True)
class RunSettings:
    """What the page may change per run. ``cfg_scale`` / ``t_exec`` None: as trained;
    ``max_steps`` None: the env's time bound; ``speed``: multiple of real time, 0 as fast as it goes."""

    cfg_scale: float | None = None
    t_exec: int | None = None
    max_steps: int | None = None
    speed: float = 1.0

    @classmethod
    def parse(cls, msg: Mapping[str, Any], defaults: RunSettings) -> RunSettings:
        """The settings of a ``run`` message (missing or null fields: ``defaults``), checked."""

        def get(name: str) -> Any:
            value = msg.get(name)
            return getattr(defaults, name) if value is None or value == "" else value

        cfg_scale, t_exec, max_steps = get("cfg_scale"), get("t_exec"), get("max_steps")
        return cls(
            cfg_scale=None if cfg_scale is None else validate.number("cfg_scale", cfg_scale),
            t_exec=None if t_exec is None else validate.integer("T_exec", t_exec, 1),
            max_steps=None if max_steps is None else validate.integer("max_steps", max_steps, 1),
            speed=validate.number("speed", get("speed"), 0.0),
        )


def run_episode(
    env: PushEnv,
    start: tuple[dict[str, np.ndarray], dict[str, Any]],
    policy: LoadedPolicy,
    guard: GuardConfig,
    spec: EpisodeSpec,
    noise_seed: int,
    settings: RunSettings,
    cameras: DisplayCameras,
    recorder: EpisodeRecorder,
    control: Control,
    send: Send,
    device: str = "cpu",
    jpeg_quality: int = 90,
) -> dict[str, Any]:
    """Run the episode ``env`` was just reset to (``start``: the reset's observation and info), until it ends, ``max_steps`` pass or the operator
    stops it; returns the outcome (``outcome``, ``detail``, ``success``, ``errors``, ``length``,
    ``wall_s``, ``cpu_s``)."""
    prompt = env.prompt
    shown = recorder.display_prompt
    controller = policy.controller(1, device, guard)
    goal = {k: env_tensor(k, prompt.goal_vector()) for k in policy.goal_keys}
    controller.reset(0, goal, noise_seed=episode_noise_seed(noise_seed, spec))
    limit = env.max_ticks if settings.max_steps is None else min(settings.max_steps, env.max_ticks)
    period = 0.0 if settings.speed == 0 else 1.0 / (env.config.control_hz * settings.speed)
    scale = cameras.size[0] / env.config.image_width_px, cameras.size[1] / env.config.image_height_px
    obs, info = start

    def show() -> None:
        table, wrist = cameras.render(env)
        fingers = env.table_camera.project(env.fingertip_positions())  # (2, 2) policy-image pixels
        recorder.add_view(table, wrist, fingers * np.array(scale))
        send(encode_frame(TABLE, draw_prompt(table, shown), JPEG, jpeg_quality))
        send(encode_frame(WRIST, wrist, JPEG, jpeg_quality))

    show()
    t0, cpu0 = time.monotonic(), time.process_time()
    deadline = t0
    outcome, detail = "", ""
    while True:
        verb = control(False)
        if verb == "pause":
            send({"type": "phase", "phase": "paused"})
            while verb not in ("resume", "stop", "shutdown"):
                verb = control(True)
            if verb == "resume":
                send({"type": "phase", "phase": "running"})
                deadline = time.monotonic()
        if verb in ("stop", "shutdown"):
            who = "the operator" if verb == "stop" else "the server shutting down"
            outcome, detail = "stopped", f"stopped by {who} at tick {info['tick']}"
            break
        full, tensors = policy_inputs(obs, info["object_poses"], controller.observation_keys)
        action = controller.act(tensors)[0].numpy()  # (7,) float64, guarded
        recorder.add_step(full, action)
        obs, _, terminated, truncated, info = env.step(action)
        show()
        send(progress_message(info, limit))
        if terminated or truncated or info["tick"] >= limit:
            outcome, detail = _ending(info, terminated, truncated, limit, env.max_ticks)
            break
        deadline += period
        pause = deadline - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        elif pause < -CATCH_UP_TICKS * period:
            deadline = time.monotonic()  # far behind (the machine is busy): real time restarts here
    return {
        "outcome": outcome,
        "detail": detail,
        "success": bool(info["success"]),
        "errors": _finite(info["errors"]),
        "length": int(info["tick"]),
        "wall_s": time.monotonic() - t0,
        "cpu_s": time.process_time() - cpu0,  # the whole server's, its video thread included
    }


def policy_inputs(
    obs: Mapping[str, np.ndarray], object_poses: np.ndarray, observation_keys: tuple[str, ...]
) -> tuple[dict[str, np.ndarray], dict[str, Tensor]]:
    """The env's observation with the object poses added (``ENV_STATE``, as upp-eval's EvalEnv
    adds them for low-dim policies), and the controller's one-slot tensors of it."""
    full = {**obs, keys.ENV_STATE: keys.env_state_vector(object_poses)}
    return full, {k: env_tensor(k, full[k][None]) for k in (*observation_keys, keys.STATE)}


def warm_up(policy: LoadedPolicy, env: PushEnv, chunks: int = 3, device: str = "cpu") -> None:
    """Predict ``chunks`` chunks on the env's current observation and prompt, discarded: an exported
    (TorchScript) policy optimizes itself during its first calls, seconds each on a busy CPU, which
    would otherwise stall the first run's first ticks."""
    controller = policy.controller(1, device, None)
    goal = {k: env_tensor(k, env.prompt.goal_vector()) for k in policy.goal_keys}
    _, tensors = policy_inputs(env.observe(), env.object_poses(), controller.observation_keys)
    for _ in range(chunks):
        controller.reset(0, goal)
        controller.act(tensors)


def progress_message(info: Mapping[str, Any], limit: int) -> dict[str, Any]:
    """The live panel: tick, the predicate's continuous errors, success so far."""
    return {
        "type": "progress",
        "tick": int(info["tick"]),
        "max_ticks": int(limit),
        "errors": _finite(info["errors"]),
        "success": bool(info["success"]),
        "failure": str(info.get("failure", "")),
    }


def _finite(errors: Mapping[str, float]) -> dict[str, float | None]:
    """JSON has no inf: a singulation with no other object reports None (no neighbour)."""
    return {k: (float(v) if math.isfinite(v) else None) for k, v in errors.items()}


def _ending(
    info: Mapping[str, Any], terminated: bool, truncated: bool, limit: int, bound: int
) -> tuple[str, str]:
    if info["success"]:
        return "success", f"goal reached at tick {info['tick']}"
    if info.get("failure"):
        return "failure", f"{info['failure']} at tick {info['tick']}"
    if truncated or limit >= bound:
        return "timeout", f"the time bound of {bound} ticks passed"
    return "timeout", f"max_steps={limit} reached"
