"""``upp-deploy``: a trained policy on a robot, through the safety layer, recorded as a dataset.

``deploy(cfg)`` (``conf/deploy.yaml``) loads a ``.ckpt``, an exported ``.pt`` or a shipped policy
(``checkpoint=cpu_x3``), connects to the robot (``robot=omy`` with ``robot.url``, or ``robot=sim``:
the simulated OM-Y server started in this process, reached through the same rosbridge client),
and runs the one receding-horizon controller at ``control_hz`` for at most ``max_ticks`` ticks with
the prompt given on the command line. Every pose passes :class:`~upp.robot.safety.SafetyLayer`
(which holds the motion guard: the controller runs without its own). The episode is recorded as a
LeRobot v3 dataset (``output_dir``; episodes append) with the prompt, like collection.

Stopping: Ctrl-C or SIGTERM ends the run at the next tick boundary (a second one at once); the arm
holds, the frames so far are saved as the episode (outcome ``interrupted``), and the process exits
with status 130 / 143. A lost connection ends it after ``safety.max_hold_s`` (outcome ``robot_error``).
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from upp import keys, validate
from upp.fileio import atomic_write_text
from upp.prompt import Prompt
from upp.robot.protocol import Observation, RobotError
from upp.robot.recording import EpisodeRecorder, resize_rgb
from upp.robot.safety import EVENTS, SafetyConfig, SafetyLayer

log = logging.getLogger(__name__)

SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


@dataclass
class StopRequest:
    """Set by a signal handler; the control loop checks it every tick."""

    event: threading.Event
    signum: int | None = None


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """SIGINT / SIGTERM request a stop at the next tick (a second signal raises KeyboardInterrupt)."""
    request = StopRequest(threading.Event())

    def handler(signum: int, _frame: Any) -> None:
        if request.event.is_set():
            raise KeyboardInterrupt(f"second {signal.Signals(signum).name}")
        request.signum = signum
        request.event.set()
        log.warning(
            "deploy: %s received: holding the arm and saving the episode", signal.Signals(signum).name
        )

    previous = {s: signal.signal(s, handler) for s in SIGNAL_EXIT}
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def make_prompt(node: DictConfig, table_hw: tuple[int, int], robot: Any) -> Prompt:
    """The command line's prompt (``image_size`` null: pixels of the recorded table image), or with
    ``prompt.task=scene`` the simulated scene's own prompt (robot=sim). The simulation resolves it
    with its oracles (the task it judges the episode on)."""
    if str(node.task) == "scene":
        if robot.sim is None:
            raise ValueError(
                "prompt.task=scene takes the simulated scene's prompt (robot=sim); give the pixels here"
            )
        prompt = robot.arm(lambda arm: arm.scene_prompt())
    else:
        prompt = _cli_prompt(node, table_hw)
    if robot.sim is not None:
        robot.arm(lambda arm: arm.set_prompt(prompt))
    return prompt


def _cli_prompt(node: DictConfig, table_hw: tuple[int, int]) -> Prompt:
    size = node.get("image_size")
    size = (table_hw[1], table_hw[0]) if size is None else tuple(int(v) for v in size)
    try:
        return Prompt(str(node.task), tuple(node.u1), tuple(node.u2), size)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"prompt: {err} (give prompt.task=displacement|grouping|singulation prompt.u1=[x,y] "
            f"prompt.u2=[x,y] in pixels of a {size[0]}x{size[1]} table image)"
        ) from None


def policy_inputs(obs: Observation, observation_keys: tuple[str, ...], image_hw: tuple[int, int]) -> dict:
    """One observation as the controller reads it (batch of 1, policy layout)."""
    import torch

    from upp.runtime.controller import env_tensor

    values: dict[str, np.ndarray] = {keys.STATE: obs.ee_pose.astype(np.float32)}
    if keys.IMAGE_TABLE in observation_keys:
        values[keys.IMAGE_TABLE] = resize_rgb(obs.table, image_hw)
    if keys.IMAGE_WRIST in observation_keys:
        values[keys.IMAGE_WRIST] = resize_rgb(obs.wrist, image_hw)
    if keys.ENV_STATE in observation_keys:
        if obs.object_poses is None:
            raise RobotError("the policy reads object poses but the robot sends none")
        values[keys.ENV_STATE] = keys.env_state_vector(obs.object_poses)
    return {k: env_tensor(k, v)[None] if not isinstance(v, torch.Tensor) else v for k, v in values.items()}


@dataclass
class LoopResult:
    outcome: str  # max_ticks | success | interrupted | robot_error | error
    message: str
    overruns: int


def run_loop(
    safety: SafetyLayer,
    act: Any,
    recorder: EpisodeRecorder,
    robot: Any,
    stop: StopRequest,
    hz: float,
    max_ticks: int,
    progress_every: int,
) -> LoopResult:
    """Tick at ``hz`` until ``max_ticks``, success (simulation), a stop request or a robot error;
    every tick's observation and command (the measured pose on a hold) is recorded."""
    period, next_t, overruns = 1.0 / hz, time.monotonic(), 0
    try:
        for tick in range(max_ticks):
            if stop.event.is_set():
                return LoopResult("interrupted", "", overruns)
            result = safety.tick(act)
            sent = result.pose if result.sent and result.pose is not None else result.observation.ee_pose
            recorder.add(result.observation, sent)
            if progress_every and (tick % progress_every == 0 or tick == max_ticks - 1):
                p = result.observation.ee_pose
                status = robot.progress()
                print(
                    f"deploy: tick {tick + 1}/{max_ticks} EE ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, "
                    f"{'sent' if result.sent else 'held'}, interventions {safety.interventions()}"
                    + (f", {status}" if status else ""),
                    flush=True,
                )
            if robot.done():
                return LoopResult("success", "", overruns)
            next_t += period
            delay = next_t - time.monotonic()
            if delay < 0:
                overruns += 1
                next_t = time.monotonic()
            elif stop.event.wait(delay):
                return LoopResult("interrupted", "", overruns)
    except RobotError as err:
        log.error("deploy: %s", err)
        return LoopResult("robot_error", str(err), overruns)
    except KeyboardInterrupt:  # a second Ctrl-C, or one outside the handler's reach
        return LoopResult("interrupted", "", overruns)
    return LoopResult("max_ticks", "", overruns)


def deploy(cfg: DictConfig) -> dict[str, Any]:
    """Run the configured policy on the configured robot once; returns the run's summary (also
    written to ``<run dir>/deploy_summary.json``) with the process's ``exit_code``."""
    import torch
    from hydra.utils import instantiate

    from upp.robot.robots import open_robot
    from upp.runtime.loading import load_policy_file

    torch.set_num_threads(validate.integer("torch_threads", cfg.torch_threads, 1))
    hz = validate.number("control_hz", cfg.control_hz, 1e-3)
    max_ticks = validate.integer("max_ticks", cfg.max_ticks, 1)
    record_hw = (
        validate.integer("record.image_height_px", cfg.record.image_height_px, 8),
        validate.integer("record.image_width_px", cfg.record.image_width_px, 8),
    )
    every = validate.integer("progress_every", cfg.progress_every, 1) if bool(cfg.progress) else 0
    safety_cfg = SafetyConfig(**OmegaConf.to_container(cfg.safety, resolve=True))
    guard = instantiate(cfg.guard)
    policy = load_policy_file(str(cfg.checkpoint), str(cfg.device), bool(cfg.use_ema))
    if policy.conditioning != "prompt":
        raise ValueError(
            f"upp-deploy gives the policy a prompt, but {cfg.checkpoint!r} is conditioned on "
            f"{policy.conditioning!r}; deploy a prompt-conditioned policy"
        )
    needs_objects = keys.ENV_STATE in policy.observation_keys
    streams = ("table", "wrist", "joints", *(("objects",) if needs_objects else ()))
    controller = policy.controller(1, str(cfg.device), guard=None)  # the safety layer guards every pose
    if cfg.noise_seed is not None:
        torch.manual_seed(int(cfg.noise_seed))

    height = None if cfg.push_height_m is None else validate.number("push_height_m", cfg.push_height_m, 0.0)

    def act(obs: Observation) -> np.ndarray:
        action = controller.act(policy_inputs(obs, policy.observation_keys, policy.image_hw))[0].numpy()
        if height is not None:
            action[2] = height  # planar pushing, as PushEnv projects every command
        return action

    t0 = time.monotonic()
    with open_robot(cfg.robot, needs_objects) as robot, stop_on_signals() as stop:
        prompt = make_prompt(cfg.prompt, record_hw, robot)
        recorder = EpisodeRecorder(
            Path(str(cfg.dataset_dir)).expanduser(),
            prompt,
            record_hw,
            round(hz),
            str(cfg.robot.robot_type),
            instantiate(cfg.video),
        )
        goal = torch.from_numpy(prompt.goal_vector()).float()
        controller.reset(
            0, {keys.GOAL: goal}, noise_seed=None if cfg.noise_seed is None else int(cfg.noise_seed)
        )
        safety = SafetyLayer(robot.backend, guard, safety_cfg, streams)
        robot.backend.wait_for_data(streams)
        name = policy.describe.get("shipped") or cfg.checkpoint
        print(f"deploy: {name} on {robot.url}, prompt {prompt}", flush=True)
        result = LoopResult("error", "the control loop raised (see the traceback)", 0)
        try:
            result = run_loop(safety, act, recorder, robot, stop, hz, max_ticks, every)
        finally:  # a crash or a second Ctrl-C still holds the arm and saves the frames
            report = safety.stop(result.outcome)
            summary = {
                "outcome": result.outcome,
                "message": result.message,
                "ticks": len(recorder),
                "wall_time_s": round(time.monotonic() - t0, 3),
                "tick_overruns": result.overruns,
                "safety": report,
                "backend": dict(robot.backend.stats()),
                "robot": robot.url,
                "policy": {
                    k: v for k, v in policy.describe.items() if isinstance(v, str | int | float | bool)
                },
                "prompt": {
                    "task": prompt.task,
                    "u1": list(prompt.u1),
                    "u2": list(prompt.u2),
                    "image_size": list(prompt.image_size),
                },
                **robot.evaluation(),
            }
            summary["episode_index"] = recorder.save(_metadata(summary, report))
            summary["dataset"] = str(recorder.root)
    run_dir = Path(str(cfg.run_dir))
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(
        run_dir / "deploy_summary.json", json.dumps(summary, indent=2, sort_keys=True, default=str)
    )
    print(
        f"deploy: {result.outcome} after {summary['ticks']} ticks; episode {summary['episode_index']} "
        f"in {recorder.root}" + (f" ({result.message})" if result.message else ""),
        flush=True,
    )
    codes = {"interrupted": SIGNAL_EXIT.get(stop.signum, 130), "robot_error": 1}
    summary["exit_code"] = codes.get(result.outcome, 0)
    return summary


def _metadata(summary: dict[str, Any], report: dict[str, int]) -> dict[str, Any]:
    """Per-episode scalars stored with the episode (a fixed set of keys: every episode has them)."""
    return {
        "outcome": summary["outcome"],
        "robot": summary["robot"],
        "policy_sha256": str(summary["policy"].get("file_sha256", "")),
        "ticks_sent": int(summary["backend"].get("sent", 0)),
        "guard_interventions": int(sum(v for k, v in report.items() if k.startswith("guard/"))),
        **{f"safety_{e}": int(report[e]) for e in EVENTS},
    }


def main() -> None:
    """``upp-deploy`` / ``python -m upp.robot.deploy`` (Hydra)."""
    import sys

    import hydra

    from upp.cli import CONFIG_DIR, _check_config_dir

    _check_config_dir()
    codes: list[int] = []

    @hydra.main(config_path=CONFIG_DIR, config_name="deploy", version_base="1.3")
    def _run(cfg: DictConfig) -> None:
        codes.append(int(deploy(cfg)["exit_code"]))

    _run()
    sys.exit(codes[0] if codes else 1)


if __name__ == "__main__":
    main()
