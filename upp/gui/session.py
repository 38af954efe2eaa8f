"""The page's worker: one thread owns the simulator, the policy, the prompt being clicked and the
run; the web server (:mod:`upp.gui.server`) only carries messages between it and the pages.

Every page connected to a server sees the same scene: clicks, task, scene and policy changes from
any page are shared. One run at a time: while a run is active only the page that started it may
pause or stop it; every other command is refused with a message saying why (and logged), and a
page that connects meanwhile is told it is watching another page's run. Bad input (a click off
the image, a run without a prompt, a policy path that does not exist, ...) is answered with an
error message to the page that sent it and a warning in the server log; the worker goes on.

Scenes are upp-eval's: preset ``table1/grouping`` with seed 0 is the first grouping episode of
``upp-eval eval/suite@suite=table1`` (evaluation seed stream), so a page run and an evaluation
episode can be compared.
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from upp import validate
from upp.eval.episodes import EpisodeSpec
from upp.gui.display import PNG, TABLE, WRIST, DisplayCameras, display_size, encode_frame
from upp.gui.draft import PromptDraft
from upp.gui.episode import RunSettings, run_episode, warm_up
from upp.gui.recorder import EpisodeRecorder
from upp.prompt import TASKS
from upp.runtime.guard import GuardConfig
from upp.runtime.loading import LoadedPolicy, load_policy_file, with_t_exec
from upp.sim.config import EnvConfig
from upp.sim.env import PushEnv
from upp.sim.scenes import preset_names, scene_sampler
from upp.sim.spec import SceneSpec
from upp.weights import shipped_names

log = logging.getLogger("upp.gui")

SendTo = Callable[[Any, int | None], None]
"""``send(message, client)``: a JSON-able dict or a binary frame to one page (None: to all)."""
CONTROL_VERBS = ("pause", "resume", "stop")
_STOP = object()


@dataclass(frozen=True)
class SessionConfig:
    """The page's starting point (``conf/gui.yaml``): policy, scene, task, display, run defaults."""

    policy: str = "cpu_x5_ft"
    preset: str = "table1/grouping"
    seed: int = 0
    task: str = "grouping"
    display_height_px: int = 480
    run: RunSettings = field(default_factory=RunSettings)
    noise_seed: int = 0
    device: str = "cpu"
    torch_threads: int | None = 1
    jpeg_quality: int = 90
    output_dir: str = "outputs/gui"

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {list(TASKS)}, got {self.task!r}")
        if self.preset not in preset_names():
            raise ValueError(f"preset must be one of {preset_names()}, got {self.preset!r}")
        validate.integer("seed", self.seed, 0)
        validate.integer("display_height_px", self.display_height_px, 16)
        validate.integer("noise_seed", self.noise_seed, 0)
        validate.integer("jpeg_quality", self.jpeg_quality, 1)


def _last_run(out_dir: Path) -> int:
    """The highest run number with a folder in ``out_dir/episodes`` (0: none)."""
    folder = out_dir / "episodes"
    runs = [int(p.name) for p in folder.iterdir() if p.name.isdigit()] if folder.is_dir() else []
    return max(runs, default=0)


class Session:
    """The worker thread and the state it owns. ``submit`` is the only method other threads call."""

    def __init__(self, cfg: SessionConfig, env_config: EnvConfig, guard: GuardConfig, send: SendTo) -> None:
        self.cfg, self.env_config, self.guard, self._send = cfg, env_config, guard, send
        self.out_dir = Path(cfg.output_dir)
        self._inbox: queue.Queue[tuple[int, Any]] = queue.Queue()
        self._thread = threading.Thread(target=self._main, name="upp-gui-worker", daemon=True)
        self.phase = "loading"
        self.policy: LoadedPolicy | None = None
        self.policy_name = ""
        self._variant: tuple[tuple[Any, ...], LoadedPolicy] | None = None
        self.env: PushEnv | None = None
        self.cameras: DisplayCameras | None = None
        self.preset, self.seed = cfg.preset, cfg.seed
        self.scene: SceneSpec | None = None
        self.draft = PromptDraft((0, 0), cfg.task)
        self._still: tuple[np.ndarray, np.ndarray] | None = None  # display-size (table, wrist) of I0
        self._last_frames: dict[int, bytes] = {}
        self.owner: int | None = None
        self.runs = _last_run(self.out_dir)  # numbering goes on in an output_dir used before
        self.last_outcome: dict[str, Any] | None = None
        self._startup_errors: list[str] = []

    # ------------------------------------------------------------------------------ threading
    def start(self) -> None:
        self._thread.start()

    def submit(self, client: int, message: Any) -> None:
        """Queue a page's message (a dict with ``type``) for the worker."""
        self._inbox.put((client, message))

    def close(self, timeout_s: float = 30.0) -> None:
        """Stop the worker: an active run ends as ``stopped`` (its files kept), then the env closes."""
        self._inbox.put((-1, _STOP))
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error("the worker did not stop within %.0f s", timeout_s)

    def _main(self) -> None:
        if self.cfg.torch_threads:
            torch.set_num_threads(int(self.cfg.torch_threads))
        try:
            self._guarded(-1, lambda: self._load_policy(self.cfg.policy))
            if self.env is None:  # no policy: show the scene at the env's own image size
                self._guarded(-1, lambda: self._build_env(self.env_config))
            self._broadcast_state()
            self._send_still()  # also kept for the pages that connect later
            while True:
                client, message = self._inbox.get()
                if message is _STOP:
                    return
                self._guarded(client, lambda c=client, m=message: self._dispatch(c, m))
        finally:
            if self.cameras is not None:
                self.cameras.close()
            if self.env is not None:
                self.env.close()

    def _guarded(self, client: int, fn: Callable[[], None]) -> None:
        """Run ``fn``; a bad input becomes a message to ``client`` and a warning, a bug a logged
        traceback: the worker never dies of a command."""
        try:
            fn()
        except (ValueError, KeyError, FileNotFoundError, RuntimeError) as err:
            self._fail(client, str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err))
        except Exception as err:
            log.exception("client %d: command failed", client)
            self._fail(client, f"internal error ({type(err).__name__}: {err}); see the server log")

    # ---------------------------------------------------------------------------- messaging
    def _fail(self, client: int, message: str) -> None:
        if client < 0:  # the worker's own start: every page that connects is told
            self._startup_errors.append(message)
            log.warning("start: %s", message)
        else:
            log.warning("client %d: %s", client, message)
        self._send({"type": "error", "message": message}, None if client < 0 else client)

    def _notice(self, message: str, client: int | None = None) -> None:
        log.info("%s%s", "" if client is None else f"client {client}: ", message)
        self._send({"type": "notice", "message": message}, client)

    def state(self, client: int | None = None) -> dict[str, Any]:
        """Everything the page's controls show."""
        p = self.policy
        return {
            "type": "state",
            "phase": self.phase,
            "you": client,
            "owner": self.owner,
            "draft": self.draft.as_dict(),
            "preset": self.preset,
            "seed": self.seed,
            "presets": preset_names(),
            "tasks": list(TASKS),
            "shipped": [n for name in shipped_names() for n in (name, f"{name}.pt")],
            "policy": None
            if p is None
            else {
                "name": self.policy_name,
                "conditioning": p.conditioning,
                "cfg_scale": p.describe.get("cfg_scale"),
                "t_exec": p.n_action_steps,
                "horizon": p.horizon,
                "image_size": [p.image_hw[1], p.image_hw[0]],
                "sha256": p.describe.get("file_sha256"),
            },
            "run": dataclasses.asdict(self.cfg.run),
            "image_size": list(self.env.config.image_size) if self.env is not None else None,
            "thresholds": dataclasses.asdict(self.env.config.thresholds) if self.env is not None else {},
            "last_outcome": self.last_outcome,
        }

    def _broadcast_state(self) -> None:
        self._send(self.state(), None)

    def _send_still(self) -> None:
        """The clicked-on image: I0 at display size with the draft drawn (PNG), and the wrist view."""
        if self._still is None:
            return
        table, wrist = self._still
        for cam, img in ((TABLE, self.draft.overlay(table)), (WRIST, wrist)):
            frame = encode_frame(cam, img, PNG)
            self._last_frames[cam] = frame
            self._send(frame, None)

    def _send_frame(self, message: Any) -> None:
        if isinstance(message, bytes):
            self._last_frames[message[0]] = message
        self._send(message, None)

    # ----------------------------------------------------------------------------- commands
    def _dispatch(self, client: int, msg: Any) -> None:
        kind = msg.get("type") if isinstance(msg, Mapping) else None
        if kind == "hello":
            return self._hello(client)
        if kind == "bye":
            return None
        if kind in CONTROL_VERBS:
            raise ValueError(f"no run is active to {kind}")
        handler = {
            "task": self._on_task,
            "click": self._on_click,
            "undo": self._on_undo,
            "clear": self._on_clear,
            "reset": self._on_reset,
            "policy": self._on_policy,
            "run": self._on_run,
        }.get(kind)
        if handler is None:
            raise ValueError(
                f"unknown message type {kind!r}; expected one of hello, task, click, undo, clear, reset, "
                "policy, run, pause, resume, stop"
            )
        if self.env is None and kind != "policy":
            raise RuntimeError("no scene is loaded (the simulator failed to start; see the server log)")
        handler(client, msg)
        return None

    def _hello(self, client: int) -> None:
        self._send(self.state(client), client)
        for frame in self._last_frames.values():
            self._send(frame, client)
        if self.policy is None:
            for message in self._startup_errors:
                self._send({"type": "error", "message": f"at start: {message}"}, client)
        if self.phase in ("running", "paused"):
            self._notice(
                f"a run started by another page (client {self.owner}) is in progress: this page watches "
                "it; its controls unlock when the run ends",
                client,
            )

    def _on_task(self, _client: int, msg: Mapping[str, Any]) -> None:
        self.draft.set_task(msg.get("task"))
        self._broadcast_state()
        self._send_still()

    def _on_click(self, _client: int, msg: Mapping[str, Any]) -> None:
        try:
            x, y = float(msg["x"]), float(msg["y"])
            size = (int(msg["display_size"][0]), int(msg["display_size"][1]))
        except (KeyError, TypeError, ValueError, IndexError):
            raise ValueError(f"a click needs numbers x, y and display_size [w, h], got {dict(msg)}") from None
        self.draft.click(x, y, size)
        self._broadcast_state()
        self._send_still()

    def _on_undo(self, _client: int, _msg: Mapping[str, Any]) -> None:
        self.draft.undo()
        self._broadcast_state()
        self._send_still()

    def _on_clear(self, _client: int, _msg: Mapping[str, Any]) -> None:
        self.draft.clear()
        self._broadcast_state()
        self._send_still()

    def _on_reset(self, _client: int, msg: Mapping[str, Any]) -> None:
        preset = msg.get("preset", self.preset)
        if preset not in preset_names():
            raise ValueError(f"scene preset must be one of {preset_names()}, got {preset!r}")
        try:
            seed = validate.integer("seed", int(msg.get("seed", self.seed)), 0)
        except (TypeError, ValueError):
            raise ValueError(f"seed must be an integer >= 0, got {msg.get('seed')!r}") from None
        self._reset_scene(preset, seed)
        self.draft.clear()
        self.last_outcome = None
        self._broadcast_state()
        self._send_still()

    def _on_policy(self, _client: int, msg: Mapping[str, Any]) -> None:
        name = msg.get("policy")
        if not isinstance(name, str) or not name.strip():
            raise ValueError(f"policy must be a shipped name or a path to a .ckpt / .pt file, got {name!r}")
        self._notice(f"loading policy {name.strip()!r} ...")
        self._load_policy(name.strip())
        self._notice(f"policy {self.policy_name!r} loaded")
        self._broadcast_state()
        self._send_still()

    # ------------------------------------------------------------------------ env and policy
    def _load_policy(self, name: str) -> None:
        loaded = load_policy_file(name, self.cfg.device)
        if loaded.conditioning != "prompt":
            raise ValueError(
                f"policy {name!r} is conditioned on {loaded.conditioning!r}; the prompt page drives "
                "prompt-conditioned policies"
            )
        old = self.env.config.image_size if self.env is not None else None
        size = (loaded.image_hw[1], loaded.image_hw[0])
        if old != size:
            # The env renders at the policy's image size, as upp-eval's does (upp.eval.run.env_config_for).
            self._build_env(self._env_config_at(size))
        try:
            warm_up(loaded, self.env, device=self.cfg.device)
        except Exception:
            if old != size and old is not None:
                self._build_env(self._env_config_at(old))  # back to the policy that stays loaded
            raise
        self.policy, self.policy_name, self._variant = loaded, name, None
        self.phase = "ready"
        log.info(
            "policy %s: %s",
            name,
            {k: loaded.describe.get(k) for k in ("conditioning", "cfg_scale", "file_sha256")},
        )

    def _env_config_at(self, size: tuple[int, int]) -> EnvConfig:
        return dataclasses.replace(self.env_config, image_width_px=size[0], image_height_px=size[1])

    def _build_env(self, config: EnvConfig) -> None:
        if self.env is not None:
            self.env.close()
        if self.cameras is not None:
            self.cameras.close()
        self.env, self.scene, self._still = PushEnv(config), None, None
        size = display_size(config.image_size, self.cfg.display_height_px)
        self.cameras = DisplayCameras(size, config.render)
        if tuple(self.draft.display_size) != size:
            self.draft = PromptDraft(size, self.draft.task)
        self._reset_scene(self.preset, self.seed)

    def _reset_scene(self, preset: str, seed: int) -> None:
        """Load scene ``seed`` of ``preset`` (upp-eval's seed stream) and render its I0 for clicking."""
        assert self.env is not None and self.cameras is not None
        scene = scene_sampler(preset, self.env.config, split="eval").sample(seed)
        self.env.reset(seed=seed, options={"scene": scene})
        self.preset, self.seed, self.scene = preset, seed, scene
        self._still = self.cameras.render(self.env)
        self.phase = "ready" if self.policy is not None else "no policy"
        log.info("scene %s seed %d: %d objects", preset, seed, len(scene.objects))

    def _policy_for(self, settings: RunSettings) -> LoadedPolicy:
        """The loaded policy with the run's CFG scale (a checkpoint reloaded with it, only when it
        differs) and T_exec (a rollout setting: the same module)."""
        assert self.policy is not None
        p = self.policy
        cfg_scale = None if settings.cfg_scale in (None, p.describe.get("cfg_scale")) else settings.cfg_scale
        if cfg_scale is not None:
            if self._variant is None or self._variant[0] != (cfg_scale,):
                self._variant = (
                    (cfg_scale,),
                    load_policy_file(self.policy_name, self.cfg.device, cfg_scale=cfg_scale),
                )
            p = self._variant[1]
        return with_t_exec(p, settings.t_exec)

    # ----------------------------------------------------------------------------------- runs
    def _on_run(self, client: int, msg: Mapping[str, Any]) -> None:
        assert self.env is not None and self.cameras is not None and self.scene is not None
        if self.policy is None:
            raise RuntimeError("no policy is loaded: choose a shipped policy or enter a path, then load it")
        settings = RunSettings.parse(msg, self.cfg.run)
        prompt = self.draft.prompt(self.env.config.image_size)  # display pixels -> policy pixels
        policy = self._policy_for(settings)
        i0 = self.env.initial_table_image
        try:
            start = self.env.reset(seed=self.seed, options={"scene": self.scene, "prompt": prompt})
        except ValueError as err:
            self.env.reset(seed=self.seed, options={"scene": self.scene})  # the scene as it was
            raise ValueError(f"the prompt does not fit the scene: {err}") from err
        if not np.array_equal(i0, self.env.initial_table_image):
            log.warning("the scene's initial image changed between the click and the run")
        self.runs += 1
        index, self.owner, self.phase = self.runs, client, "running"
        points = ", ".join(f"({x:g}, {y:g})" for x, y in self.draft.points)
        log.info(
            "run %d started by client %d: %s prompt u1=%s u2=%s on the %dx%d policy image (clicked %s on "
            "the %dx%d page image); cfg_scale=%s T_exec=%d max_steps=%s speed=%g",
            index,
            client,
            prompt.task,
            prompt.u1,
            prompt.u2,
            *prompt.image_size,
            points,
            *self.draft.display_size,
            policy.describe.get("cfg_scale"),
            policy.n_action_steps,
            settings.max_steps,
            settings.speed,
        )
        self._broadcast_state()
        self._send(
            {
                "type": "started",
                "run": index,
                "prompt": {
                    "task": prompt.task,
                    "u1": list(prompt.u1),
                    "u2": list(prompt.u2),
                    "image_size": list(prompt.image_size),
                },
                "cfg_scale": policy.describe.get("cfg_scale"),
                "t_exec": policy.n_action_steps,
            },
            None,
        )
        spec = EpisodeSpec(self.preset, self.seed)
        recorder: EpisodeRecorder | None = None
        try:
            recorder = EpisodeRecorder(
                self.out_dir / "episodes" / f"{index:03d}",
                prompt,
                prompt.resized(self.cameras.size),
                self.env.config.control_hz,
            )
            result = run_episode(
                self.env,
                start,
                policy,
                self.guard,
                spec,
                self.cfg.noise_seed,
                settings,
                self.cameras,
                recorder,
                self._control,
                self._send_frame,
                self.cfg.device,
                self.cfg.jpeg_quality,
            )
            files = recorder.finish(
                self.seed,
                {
                    "preset": self.preset,
                    "policy": self.policy_name,
                    "outcome": result["outcome"],
                    "cfg_scale": float(policy.describe.get("cfg_scale") or 0.0),
                    "t_exec": policy.n_action_steps,
                    "source": "upp-gui",
                },
            )
        except BaseException:
            if recorder is not None:
                recorder.abort()
            raise
        finally:
            self.owner, self.phase = None, "ready"
        downloads = {k: f"/episodes/{index}/{k}" for k in files}
        self.last_outcome = {"type": "outcome", "run": index, **result, "downloads": downloads}
        log.info(
            "run %d ended: %s (%s) after %d ticks in %.1f s (%.1f s of CPU); errors %s; files %s",
            index,
            result["outcome"],
            result["detail"],
            result["length"],
            result["wall_s"],
            result["cpu_s"],
            result["errors"],
            {k: str(v) for k, v in files.items()},
        )
        self._send(self.last_outcome, None)
        self._broadcast_state()

    def _control(self, block: bool) -> str | None:
        """The run's view of the inbox: handles what arrived, returns the owner's latest verb."""
        verb = None
        while True:
            try:
                client, msg = (
                    self._inbox.get(timeout=0.5) if block and verb is None else self._inbox.get_nowait()
                )
            except queue.Empty:
                if block and verb is None:
                    continue
                return verb
            if msg is _STOP:
                self._inbox.put((client, msg))  # seen again by the main loop once the run ended
                self._notice("the server is shutting down: the run stops")
                return "shutdown"
            kind = msg.get("type") if isinstance(msg, Mapping) else None
            if kind == "hello":
                self._hello(client)
            elif kind == "bye":
                if client == self.owner:
                    self.owner = None
                    self._notice(
                        f"the page that started the run (client {client}) left: any page may stop it"
                    )
            elif client != self.owner and self.owner is not None:
                self._fail(
                    client,
                    f"a run started by another page (client {self.owner}) is in progress: this page "
                    "watches it; its controls unlock when the run ends",
                )
            elif kind in CONTROL_VERBS:
                verb = kind
                log.info("client %d: %s", client, kind)
            else:
                self._fail(client, f"a run is in progress: pause or stop it before {kind!r}")
