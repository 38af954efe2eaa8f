"""The unified pushing policy: encoders + goal conditioning + DiT denoiser + objective, with the
normalization statistics and the LeRobot-style inference API.

Data flow of one chunk (paper, Fig. 2):

    batch (raw: uint8 images, EE poses in m, goal vector)
      -> [crop: random in training, centred in eval; moves the prompt pixels with the table crop]
      -> normalize q (and object poses) to [-1, 1]
      -> per-step perception features (shared image backbone + spatial softmax, or object poses)
      -> goal feature g (prompt vector / goal-image features; null goal for CFG and dropout)
      -> observation tokens: Transformer over concat(features_t, q_t, g)        (once per chunk)
      -> objective solver over the DiT denoiser (cond and null rows batched, CFG) (K passes)
      -> unnormalize -> (B, T_pred, 7) EE poses in robot units

Training (``forward``) replaces g by the null goal with probability ``dropout_prob`` (owned by the
conditioner) and regresses the objective's target on the non-padded steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import torch
from torch import Tensor, nn

from upp import keys
from upp.models.conditioning import GoalConditioner
from upp.models.crop import PromptAwareCrop
from upp.models.encoder import PerceptionEncoder
from upp.models.task_frame import chunk_into, chunk_out, frame_from_points, pose_into, task_frame_stats
from upp.normalize import ACTION_FRAMES, MinMaxNormalizer, absolute_from_relative, relative_to_state
from upp.objectives.base import ModelFn, Objective, masked_mse
from upp.objectives.cfg import guided_model_fn
from upp.runtime.controller import RecedingHorizonController

_NORMALIZED = {keys.STATE: "state", keys.ACTION: "action", keys.ENV_STATE: "env_state"}
_DIMS = {keys.STATE: keys.STATE_DIM, keys.ACTION: keys.ACTION_DIM, keys.ENV_STATE: keys.ENV_STATE_DIM}


class Policy(nn.Module):
    """Goal-conditioned action-chunk policy (flow matching or diffusion).

    Args:
        encoder: per-step perception features, a :class:`~upp.models.encoder.PerceptionEncoder`
            (its interface: input keys, feature size, image encoder, raw inputs, goal reading).
            Built from ``conf/model/encoder``.
        obs_encoder: partial ``ObservationEncoder`` (completed with feature/state/goal sizes).
        denoiser: partial ``DiT`` (completed with action/horizon/obs/goal sizes).
        objective: ``FlowMatching`` or ``Diffusion``.
        conditioning: partial ``GoalConditioner`` (completed with the shared image encoder).
        n_obs_steps, horizon, n_action_steps: T_obs, T_pred, T_exec.
        cfg_scale: guidance scale gamma (paper 5.0); 1 disables guidance (one pass of B rows).
        num_inference_steps: solver steps K (None: the objective's default, FM 5, DDIM 10).
        crop_ratio: prompt-aware crop (None: no crop).
        image_shape: expected (H, W) of the camera images, checked on input (None: any).
        min_range: normalization range floor (see ``upp.normalize``).
        goal_image_encoder: an ``ImageEncoder`` for the goal image when ``encoder`` reads no images
            (goal-image conditioning with the low-dim encoder); ignored otherwise.
        action_frame: ``"absolute"`` (paper: chunk of EE poses in the world frame) or
            ``"relative"`` (positions relative to the current EE position q_t, orientation
            absolute; normalized with ``keys.ACTION_RELATIVE`` statistics). Relative chunks take
            away the "copy the current pose" shortcut: expert commands sit millimetres from the
            measured pose, so an absolute-pose model can score well while standing still.
            ``"task"``: relative chunks in the task frame of the prompt (``upp.models.task_frame``:
            origin at the prompted object, x axis towards the prompt's second point, yaw modulo
            pi), the observed EE pose in the same frame, and the encoder's offsets turned into it;
            needs prompt conditioning and an encoder that back-projects the prompt
            (``ObjectTokenEncoder``). Pushing looks the same in every task frame, so each
            demonstration teaches every direction at once.
            Inputs and outputs of ``predict_chunk`` are world-frame poses in every case.
    """

    def __init__(
        self,
        encoder: PerceptionEncoder,
        obs_encoder: Callable[..., nn.Module],
        denoiser: Callable[..., nn.Module],
        objective: Objective,
        conditioning: Callable[..., GoalConditioner],
        n_obs_steps: int = 2,
        horizon: int = 16,
        n_action_steps: int = 8,
        cfg_scale: float = 5.0,
        num_inference_steps: int | None = None,
        crop_ratio: float | None = None,
        image_shape: tuple[int, int] | list[int] | None = None,
        min_range: float = 1e-2,
        goal_image_encoder: nn.Module | None = None,
        action_frame: str = "absolute",
    ) -> None:
        super().__init__()
        if n_obs_steps < 1 or horizon < 1 or not 1 <= n_action_steps <= horizon:
            raise ValueError(
                f"need n_obs_steps >= 1 and 1 <= n_action_steps <= horizon, got n_obs_steps={n_obs_steps}, "
                f"horizon={horizon}, n_action_steps={n_action_steps}"
            )
        if not (isinstance(cfg_scale, int | float) and math.isfinite(cfg_scale)):
            raise ValueError(f"cfg_scale must be a finite number, got {cfg_scale!r}")
        if action_frame not in ACTION_FRAMES:
            raise ValueError(f"action_frame must be one of {list(ACTION_FRAMES)}, got {action_frame!r}")
        if num_inference_steps is not None and num_inference_steps < 1:
            raise ValueError(f"num_inference_steps must be >= 1 or None, got {num_inference_steps}")
        self.n_obs_steps = int(n_obs_steps)  # T_obs
        self.horizon = int(horizon)  # T_pred
        self.n_action_steps = int(n_action_steps)  # T_exec
        self.cfg_scale = float(cfg_scale)
        self.num_inference_steps = int(num_inference_steps or objective.default_num_steps)
        self.image_shape = tuple(int(s) for s in image_shape) if image_shape is not None else None
        self.action_frame = action_frame

        self.encoder = encoder
        if not isinstance(encoder, PerceptionEncoder):
            raise TypeError(
                f"encoder must be a upp.models.encoder.PerceptionEncoder, got {type(encoder).__name__}"
            )
        image_encoder = encoder.image_encoder
        # A policy that reads no images (object poses) can still be goal-image conditioned: the
        # goal image then goes through its own encoder (owned, trained and saved here).
        self.goal_image_encoder = goal_image_encoder if image_encoder is None else None
        self.goal_encoder = conditioning(image_encoder=image_encoder or self.goal_image_encoder)
        if self.goal_encoder.name != "goal_image":
            self.goal_image_encoder = None
        if crop_ratio is not None and image_encoder is None:
            raise ValueError(
                f"crop_ratio={crop_ratio} needs an image encoder; {type(encoder).__name__} reads no images"
            )
        self.crop = PromptAwareCrop(crop_ratio) if crop_ratio is not None else None
        goal_dim = self.goal_encoder.dim
        self.obs_encoder = obs_encoder(
            feature_dim=encoder.out_dim, state_dim=keys.STATE_DIM, goal_dim=goal_dim, n_obs_steps=n_obs_steps
        )
        self.denoiser = denoiser(
            action_dim=keys.ACTION_DIM, horizon=horizon, obs_dim=self.obs_encoder.dim, goal_dim=goal_dim
        )
        self.objective = objective
        if action_frame == "task" and (
            self.conditioning != "prompt" or not hasattr(encoder, "prompt_points")
        ):
            raise ValueError(
                "action_frame='task' needs prompt conditioning and an encoder that back-projects the prompt "
                f"(ObjectTokenEncoder); got conditioning={self.conditioning!r}, encoder={type(encoder).__name__}"
            )
        # Object poses are min-max normalized unless the encoder reads them in robot units
        # (``ObjectTokenEncoder`` projects them through the camera).
        env_state_raw = not encoder.normalizes_env_state
        norm_keys = [keys.STATE, keys.ACTION] + [
            k for k in encoder.input_keys if k == keys.ENV_STATE and not env_state_raw
        ]
        self.normalizers = nn.ModuleDict(
            {_NORMALIZED[k]: MinMaxNormalizer(_DIMS[k], min_range, name=k) for k in norm_keys}
        )
        self._controller: RecedingHorizonController | None = (
            None  # upp.runtime's controller behind select_action, made on first use
        )

    # ------------------------------------------------------------------ description
    @property
    def conditioning(self) -> str:
        """The goal conditioning: ``"prompt"``, ``"goal_image"`` or ``"none"``."""
        return self.goal_encoder.name

    @property
    def observation_keys(self) -> tuple[str, ...]:
        """Per-step observation keys (the T_obs history that ``select_action`` keeps)."""
        return (*self.encoder.input_keys, keys.STATE)

    @property
    def goal_keys(self) -> tuple[str, ...]:
        return tuple(self.goal_encoder.input_keys)

    @property
    def episode_keys(self) -> tuple[str, ...]:
        """Per-episode entries (B, ...) the encoder reads besides the window, each the first value of
        a per-step key (``keys.EPISODE_START_SOURCES``; the controller keeps them from the first
        observation after a reset)."""
        return tuple(self.encoder.episode_keys)

    @property
    def input_keys(self) -> tuple[str, ...]:
        """Batch keys ``predict_chunk`` reads, in the exported sampler's input order: the window's,
        the goal's, the episode's."""
        return (*self.observation_keys, *self.goal_keys, *self.episode_keys)

    @property
    def required_keys(self) -> tuple[str, ...]:
        """Batch keys ``forward`` needs (``ACTION_IS_PAD`` is optional)."""
        return (*self.input_keys, keys.ACTION)

    @property
    def uses_guidance(self) -> bool:
        return self.conditioning != "none" and self.cfg_scale != 1.0

    def describe(self) -> dict[str, Any]:
        """What was built, for run logs: conditioning, objective, sizes, where the weights came from."""
        image_encoder = self.encoder.image_encoder
        return {
            "conditioning": self.conditioning,
            "objective": self.objective.name,
            "encoder": type(self.encoder).__name__,
            "weights_source": image_encoder.weights_source if image_encoder is not None else "none",
            "backbone_norm": getattr(image_encoder.trunk, "norm", None)
            if image_encoder is not None
            else None,
            "num_inference_steps": self.num_inference_steps,
            "cfg_scale": self.cfg_scale,
            "parameters": sum(p.numel() for p in self.parameters()),
        }

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        """ "backbone": the image trunk (trained at a lower lr); "rest": everything else."""
        image_encoder = self.encoder.image_encoder
        backbone = list(image_encoder.trunk.parameters()) if image_encoder is not None else []
        ids = {id(p) for p in backbone}
        return {"backbone": backbone, "rest": [p for p in self.parameters() if id(p) not in ids]}

    def set_normalization(self, stats: Mapping[str, Mapping[str, Any]]) -> None:
        """Store min/max of each normalized key (STATE, ACTION, and ENV_STATE for the low-dim encoder;
        with ``action_frame="relative"`` or ``"task"`` the action normalizer takes ``keys.ACTION_RELATIVE``;
        in the task frame the STATE and ACTION ranges become rotation-invariant ones,
        ``upp.models.task_frame.task_frame_stats``)."""
        source = {k: k for k in self.normalized_keys()}
        if self.action_frame in ("relative", "task"):
            source[keys.ACTION] = keys.ACTION_RELATIVE
        missing = [s for s in source.values() if s not in stats]
        if missing:
            raise KeyError(f"normalization stats missing keys {missing}; got {sorted(stats)}")
        for key, src in source.items():
            entry = stats[src]
            if self.action_frame == "task" and key in (keys.STATE, keys.ACTION):
                entry = task_frame_stats(entry, about_origin=key == keys.ACTION)
            self.normalizers[_NORMALIZED[key]].set_stats(entry)

    def normalized_keys(self) -> list[str]:
        """The batch keys the policy min-max normalizes (the stats it stores)."""
        return [k for k, name in _NORMALIZED.items() if name in self.normalizers]

    def normalizer(self, key: str) -> MinMaxNormalizer:
        """The normalizer of ``key`` (one of :meth:`normalized_keys`)."""
        return self.normalizers[_NORMALIZED[key]]  # type: ignore[return-value]

    # ------------------------------------------------------------------ input handling
    def _device(self) -> torch.device:
        return self.normalizer(keys.STATE).center.device

    def _check_batch(self, batch: Mapping[str, Tensor], training: bool) -> int:
        needed = self.required_keys if training else self.input_keys
        missing = [k for k in needed if k not in batch]
        if missing:
            raise KeyError(
                f"batch is missing {missing} (conditioning={self.conditioning!r}, "
                f"encoder={type(self.encoder).__name__}); got {sorted(batch)}"
            )
        b = batch[keys.STATE].shape[0]
        t = self.n_obs_steps
        expect: dict[str, tuple[int | None, ...]] = {keys.STATE: (b, t, keys.STATE_DIM)}
        for k in self.encoder.input_keys:
            expect[k] = (b, t, 3, None, None) if k != keys.ENV_STATE else (b, t, keys.ENV_STATE_DIM)
        for k in self.episode_keys:
            expect[k] = (b, keys.ENV_STATE_DIM)
        if keys.GOAL in self.goal_keys:
            expect[keys.GOAL] = (b, None)
        if keys.GOAL_IMAGE in self.goal_keys:
            expect[keys.GOAL_IMAGE] = (b, 3, None, None)
        if training:
            expect[keys.ACTION] = (b, self.horizon, keys.ACTION_DIM)
            if keys.ACTION_IS_PAD in batch:
                expect[keys.ACTION_IS_PAD] = (b, self.horizon)
        for k, shape in expect.items():
            got = tuple(batch[k].shape)
            if len(got) != len(shape) or any(
                s is not None and g != s for g, s in zip(got, shape, strict=True)
            ):
                pretty = tuple("*" if s is None else s for s in shape)
                raise ValueError(f"{k!r} must have shape {pretty}, got {got}")
        for k in self.encoder.input_keys:
            if k == keys.ENV_STATE:
                continue
            if batch[k].dtype != torch.uint8:
                raise ValueError(
                    f"{k!r} must be uint8 (the policy scales images itself), got {batch[k].dtype}"
                )
            if self.image_shape is not None and tuple(batch[k].shape[-2:]) != self.image_shape:
                raise ValueError(
                    f"{k!r} must be {self.image_shape} (H, W) images, got {tuple(batch[k].shape[-2:])}"
                )
        return b

    def _prepare(self, batch: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """A new batch on the policy's device, cropped, with normalized low-dim inputs (no mutation)."""
        device = self._device()
        wanted = (*self.required_keys, keys.ACTION_IS_PAD)
        out = {k: batch[k].to(device, non_blocking=True) for k in wanted if k in batch}
        if self.action_frame == "relative" and keys.ACTION in out:
            out[keys.ACTION] = relative_to_state(out[keys.ACTION].float(), out[keys.STATE][:, -1].float())
        if self.action_frame == "task":
            frame = self.task_frame(out)
            out[keys.TASK_FRAME] = frame
            if keys.ACTION in out:
                out[keys.ACTION] = chunk_into(out[keys.ACTION].float(), out[keys.STATE][:, -1].float(), frame)
        if self.crop is not None:
            out = self.crop(out)
        if self.encoder.reads_raw_state:
            out[keys.STATE_RAW] = out[keys.STATE].float()  # (B, T_obs, 7) before normalization
        if self.action_frame == "task":
            out[keys.STATE] = pose_into(out[keys.STATE].float(), out[keys.TASK_FRAME])
        for key in self.normalized_keys():
            if key in out:
                out[key] = self.normalizer(key).normalize(out[key].float())
        return out

    def task_frame(self, batch: Mapping[str, Tensor]) -> Tensor:
        """(B, 4) task frames of the batch's prompts (``upp.models.task_frame``), from the goal as
        given: guidance's null rows share their row's frame, so both predict in the same axes."""
        p1, p2 = self.encoder.prompt_points(batch[keys.GOAL].to(self._device()).float())
        return frame_from_points(p1, p2)

    @property
    def _encoder_reads_goal(self) -> bool:
        """The encoder reads the prompt's goal vector (``ObjectTokenEncoder(goal_relative=True)``);
        under goal-image or no conditioning there is none and it gets None."""
        return self.encoder.reads_goal and self.conditioning == "prompt"

    def _observation(self, batch: Mapping[str, Tensor], goal: Tensor) -> tuple[Tensor, Tensor]:
        """(perception features (B, T_obs, [N,] F), normalized state (B, T_obs, 7)). ``goal`` is the
        goal feature after the null substitution (for the prompt: the goal vector itself)."""
        if self.encoder.reads_goal:
            return self.encoder(batch, goal if self._encoder_reads_goal else None), batch[keys.STATE]
        return self.encoder(batch), batch[keys.STATE]

    # ------------------------------------------------------------------ training
    def forward(self, batch: Mapping[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        """Training loss on a batch (see ``upp.keys``): (scalar loss, detached info scalars)."""
        b = self._check_batch(batch, training=True)
        data = self._prepare(batch)
        drop = self.goal_encoder.drop_mask(b, self._device())  # (B,) null-goal rows (training only)
        goal = self.goal_encoder(data, force_drop=drop)  # (B, G)
        features, state = self._observation(data, goal)
        obs_tokens = self.obs_encoder(features, state, goal)  # (B, T_obs, D)
        example = self.objective.training_example(data[keys.ACTION])
        pred = self.denoiser(example.noisy, example.time, obs_tokens, goal)  # (B, T_pred, 7)
        loss = masked_mse(pred, example.target, data.get(keys.ACTION_IS_PAD))
        info = {"goal_drop_frac": drop.float().mean().detach()}
        if keys.ACTION_IS_PAD in data:
            info["action_pad_frac"] = data[keys.ACTION_IS_PAD].float().mean().detach()
        return loss, info

    # ------------------------------------------------------------------ inference
    def make_model_fn(self, data: Mapping[str, Tensor]) -> ModelFn:
        """Encode a prepared batch once and return the (guided) denoiser ``(x, time) -> prediction``.

        With guidance, the observation tokens are built for 2B rows (conditional, then null goal)
        and every solver step is one denoiser call on 2B rows. Perception runs once, on B rows
        (an encoder that reads the goal, a cheap low-dim one, runs on the 2B rows instead).
        """
        b = data[keys.STATE].shape[0]
        if not self.uses_guidance:
            goal = self.goal_encoder(data, force_drop=torch.zeros(b, dtype=torch.bool, device=self._device()))
            features, state = self._observation(data, goal)
            obs_tokens = self.obs_encoder(features, state, goal)
            return lambda x, time: self.denoiser(x, time, obs_tokens, goal)
        goal2 = self.goal_encoder.cfg_pair(data)  # (2B, G): g rows then null rows
        if self._encoder_reads_goal:
            data2 = {k: torch.cat([v, v]) for k, v in data.items() if k != keys.GOAL_IMAGE}
            features2, state2 = self._observation(data2, goal2)
        else:
            features, state = self._observation(data, goal2[:b])
            features2, state2 = torch.cat([features, features]), torch.cat([state, state])
        obs2 = self.obs_encoder(features2, state2, goal2)
        return guided_model_fn(lambda x, time: self.denoiser(x, time, obs2, goal2), self.cfg_scale)

    def sample_normalized(self, batch: Mapping[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """Action chunk in normalized units (B, T_pred, 7), from raw inputs and optional initial noise."""
        b = self._check_batch(batch, training=False)
        data = self._prepare(batch)
        shape = (b, self.horizon, keys.ACTION_DIM)
        if noise is None:
            noise = torch.randn(shape, device=self._device())
        elif tuple(noise.shape) != shape:
            raise ValueError(f"noise must have shape {shape}, got {tuple(noise.shape)}")
        model_fn = self.make_model_fn(data)
        return self.objective.sample(
            model_fn, noise.to(self._device(), torch.float32), self.num_inference_steps
        )

    @torch.no_grad()
    def predict_chunk(self, batch: Mapping[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """(B, T_pred, 7) actions in robot units for an observation window and goal.

        batch holds the T_obs window ``(B, T_obs, ...)`` of ``observation_keys`` plus the goal
        (``GOAL (B, 8)`` or ``GOAL_IMAGE (B, 3, H, W)``). ``noise`` (B, T_pred, 7) pins the initial
        sample. Runs in the module's current mode (call ``.eval()`` for deployment).
        """
        return self.decode_actions(self.sample_normalized(batch, noise), batch)

    def decode_actions(self, normalized: Tensor, batch: Mapping[str, Tensor]) -> Tensor:
        """Normalized chunk (B, T_pred, 7) -> world-frame EE poses; ``batch`` gives the raw
        current state q_t (``batch[STATE][:, -1]``) for relative chunks."""
        actions = self.normalizer(keys.ACTION).unnormalize(normalized)
        now = batch[keys.STATE][:, -1].to(actions.device, actions.dtype)
        if self.action_frame == "relative":
            actions = absolute_from_relative(actions, now)
        elif self.action_frame == "task":
            actions = chunk_out(actions, now, self.task_frame(batch))
        return actions

    def reset(self) -> None:
        """Forget the observation history and queued actions (call at every episode start)."""
        self._controller = None

    @torch.no_grad()
    def select_action(self, obs: Mapping[str, Tensor]) -> Tensor:
        """(B, 7): the next action. ``obs`` holds single-step ``observation_keys`` (B, ...) and the goal.

        LeRobot's policy API over the one receding-horizon controller
        (:class:`upp.runtime.controller.RecedingHorizonController`, one slot per batch row, no
        motion guard: a model-level call; the paths to an env or a robot guard their commands):
        the last T_obs observations (the first one repeated after ``reset``), a chunk every
        ``n_action_steps`` calls, its first ``n_action_steps`` actions executed.
        """
        missing = [k for k in (*self.observation_keys, *self.goal_keys) if k not in obs]
        if missing:
            raise KeyError(f"observation is missing {missing}; got {sorted(obs)}")
        b = obs[self.observation_keys[0]].shape[0]
        if self._controller is None or self._controller.n_slots != b:
            self._controller = RecedingHorizonController(
                self.predict_chunk,
                b,
                self.n_obs_steps,
                self.n_action_steps,
                self.horizon,
                self.observation_keys,
                episode_keys=self.episode_keys,
            )
            for s in range(b):
                self._controller.reset(s, {})
        for s in range(b):  # the goal as given with this observation
            self._controller.set_goal(s, {k: obs[k][s] for k in self.goal_keys})
        return self._controller.act(obs).to(self._device(), torch.float32)
