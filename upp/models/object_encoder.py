"""Object tokens from object poses, in the frame of the prompt: the low-dimensional counterpart of
the image encoder's spatial-softmax keypoints.

Why: the prompt gives pixels on the table-camera image, the environment state gives object poses
on the table. The image policy compares the two for free, because its keypoints are image
coordinates too. A low-dimensional policy fed raw world poses must instead learn the camera
projection from the prompts of a few hundred demonstrations before it can even tell which object
was clicked. This encoder projects every object's top-face centre through the table camera's
calibration into normalized image coordinates (the goal vector's frame, ``upp.prompt``), so
"which object is under u1" becomes a comparison of two numbers in one token.

With ``layout="tokens"``, one token per object and observation step: the observation
encoder concatenates q_t and the goal g onto every token, so each token holds the clicked pixels
and its own object's projection side by side, and the denoiser's cross-attention can pick the
prompted object. The set has no slot order to learn (no slot embedding); empty slots are
all-zero features with ``present = 0``.

Per-object features (7): present, x and y scaled to [-1, 1] over the workspace, cos 2 theta and
sin 2 theta (a cuboid is symmetric modulo pi, so 2 theta is its continuous orientation), and the
projected (u / W, v / H).

With ``ee_relative_scale_m`` set (the ``objects`` config: 0.1 m), two more: the object's offset
from the EE at the same step, ``(xy - ee_xy_t) / scale``. Pushing is local: where to put the
pusher next depends on where the block is *relative to the pusher*. The offsets use the raw EE
position (``keys.STATE_RAW``, passed by the policy), not the min-max-normalized q.

With ``goal_relative`` (the ``objects`` config), four more: each object's offset from the two
prompt points back-projected onto the table through the same calibration, ``(P1 - xy) / scale``
and ``(P2 - xy) / scale`` (for singulation, whose goal vector holds a direction, P2 is the point a
tenth of the image along it from u1). Where to push a block depends on where the goal lies from it
in the table frame; in image coordinates that is a perspective map the model would have to learn
from a few hundred demonstrations. The goal comes from the policy *after* the null-goal
substitution, so the null goal (dropout, CFG's null branch) zeroes these features like every other
use of g; under goal-image conditioning there are no prompt points and they are zero throughout.

In the task frame (the policy's ``action_frame="task"``, ``upp.models.task_frame``) the batch holds
each row's frame, and every vector feature turns into it: the offsets from the EE and from the
prompt points, and the orientation (cos 2 (theta - phi), sin 2 (theta - phi)). The workspace-scaled
position and the projection stay in the world: where the task lies on the table still tells the
policy how close the workspace's edges are.

``layout``: ``"tokens"`` (one token per object, as above) or ``"flat"`` (the features of all slots
concatenated per step -> MLP -> one token per step; the ``objects`` config). With per-object tokens
the denoiser's cross-attention must find the prompted object and relate it to the others on its
own, which a small CPU-size model learns slowly. The flat layout reads slots in their order (the
env's object order) and gives up the set structure; the EE and prompt-point offsets carry what the
per-object comparison did. What was measured for each of these choices: docs/results.md, "What the
diagnosis found".

``slot_order`` (flat layout's companion; default ``"env"``, what every checkpoint before
2026-12-25 reads) puts the slots in an order the prompt fixes instead of the env's: first the object
nearest P1 (the block the prompt names), then the object nearest P2 among the rest (grouping's second
block; for displacement and singulation the object nearest the goal point or along the direction),
then the others by distance from P1, empty slots last. Without it the flat MLP must learn, for every
slot, "is this the clicked block", from where the prompted block sits in an arbitrary order, and the
env's order (or a detector's) says nothing about the task.

- ``"prompt"``: the order of the window's current (last) step, kept for its earlier steps. Stateless,
  but the pushed block leaves P1: in the x6 expert data another block becomes the nearest to P1
  during 15 % of displacement, 29 % of grouping and 94 % of singulation episodes, and the slots swap.
- ``"episode"``: the order of the episode's first frame (``keys.ENV_STATE_START``: the window
  dataset gives each episode's first row, the controller the first observation after a reset), kept
  by the env's object identity (its slot index) for the whole episode. Needs an env whose slots keep
  their objects (the simulator's poses; a detector's slots do not, :class:`DetectedObjectEncoder`
  refuses it).

The null goal's points are zero (the world origin, off the table), so its rows are ordered by
distance from there: a function of the poses alone, the prompt not leaking into the unconditional
branch. Without a goal (goal-image conditioning) the env's order stays.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch import Tensor, nn

from upp import keys
from upp.camera import back_project_normalized, project_normalized
from upp.models.lowdim_encoder import EnvStateEncoder
from upp.models.table_projection import camera_tensors
from upp.models.task_frame import frame_yaw, rotate_into
from upp.prompt import GOAL_DIM, task_index


def _field(camera: Mapping[str, object] | object, name: str) -> object:
    return camera[name] if isinstance(camera, Mapping) else getattr(camera, name)


OBJECT_TOKEN_FEATURES = 7  # without the EE-relative offsets (2 more with ee_relative_scale_m)
LAYOUTS = ("tokens", "flat")
SLOT_ORDERS = ("env", "prompt", "episode")


def prompt_slot_order(xy: Tensor, present: Tensor, p1: Tensor, p2: Tensor) -> Tensor:
    """Slot permutation (B, N) for poses ``xy`` (B, N, 2) with ``present`` (B, N) in {0, 1} and the
    prompt points ``p1``, ``p2`` (B, 2): the object nearest P1, then the object nearest P2 among
    the rest, then the others by distance from P1, empty slots last (their env order kept)."""
    n = xy.shape[1]
    far = torch.finfo(xy.dtype).max
    absent = present < 0.5
    d1 = torch.linalg.vector_norm(xy - p1[:, None, :], dim=-1).masked_fill(absent, far)
    d2 = torch.linalg.vector_norm(xy - p2[:, None, :], dim=-1).masked_fill(absent, far)
    slots = torch.arange(n, device=xy.device)[None, :]  # (1, N); comparisons, not scatter: traceable
    is_first = slots == d1.argmin(dim=1, keepdim=True)
    is_second = (slots == d2.masked_fill(is_first, far).argmin(dim=1, keepdim=True)) & ~absent
    # rank: first 0, second 1, the other present slots 2 + their distance from P1, empty slots last
    # (by index, which keeps their order); one stable sort of these keys is the order.
    rest = torch.where(absent, 4.0e6 + slots.to(xy.dtype), 2.0 + d1.clamp(max=1.0e6))
    key = torch.where(is_first, torch.zeros_like(d1), torch.where(is_second, torch.ones_like(d1), rest))
    return torch.sort(key, dim=1, stable=True).indices


class ObjectTokenEncoder(EnvStateEncoder):
    """``ENV_STATE`` in robot units ``(B, T, MAX_OBJECTS * 4)`` -> tokens ``(B, T, MAX_OBJECTS, out_dim)``
    (layout ``"tokens"``) or ``(B, T, out_dim)`` (layout ``"flat"``).

    Args:
        camera: the table camera's calibration, the same fields as ``upp.camera.CameraConfig``:
            ``pos_m``, ``lookat_m``, ``up`` (extrinsics, world frame), ``fx_px``, ``fy_px``,
            ``cx_px``, ``cy_px`` at ``ref_width_px`` x ``ref_height_px`` (intrinsics). The conf
            reads them from ``env.table_camera``; on a real rig, give its calibration.
        workspace_x_m, workspace_y_m: (lo, hi) table region mapped to [-1, 1].
        point_height_m: height of the projected point (a block's top face, where people click).
        hidden_dim, out_dim: the per-object MLP.
        ee_relative_scale_m: add each object's offset from the EE position, divided by this length
            (None: no offsets, the features of checkpoints trained before they existed).
        layout: ``"tokens"`` (one per object) or ``"flat"`` (one per step; see the module doc).
        goal_relative: add each object's offset from the back-projected prompt points (needs
            ``ee_relative_scale_m`` for the length scale). The policy passes the goal vector under
            prompt conditioning and None otherwise (goal image: no prompt points, zeros as for
            the null goal).
        pixel_direction: a singulation goal vector holds its direction in *pixels* (``upp.prompt``);
            True steps along it in pixels, so P2 lies in the clicked direction. False (what
            checkpoints trained before 2026-12-24 read) adds it to the normalized u1 as it is,
            which turns it by the image's aspect ratio (up to 8 degrees at 4:3).
        slot_order: ``"env"`` (the slots as the env or detector gives them), ``"prompt"`` or
            ``"episode"`` (the prompted block first, ordered at the window's current step or at the
            episode's first frame; see the module doc). Both need ``goal_relative``.
    """

    normalizes_env_state = False  # reads object poses in robot units (the policy leaves them raw)

    def __init__(
        self,
        camera: Mapping[str, object] | object,
        workspace_x_m: Sequence[float] = (0.15, 0.45),
        workspace_y_m: Sequence[float] = (-0.30, 0.30),
        point_height_m: float = 0.03,
        hidden_dim: int = 128,
        out_dim: int = 128,
        ee_relative_scale_m: float | None = None,
        layout: str = "tokens",
        goal_relative: bool = False,
        pixel_direction: bool = False,
        slot_order: str = "env",
    ) -> None:
        super().__init__()
        self.pixel_direction = bool(pixel_direction)
        if slot_order not in SLOT_ORDERS:
            raise ValueError(f"slot_order must be one of {list(SLOT_ORDERS)}, got {slot_order!r}")
        if slot_order != "env" and not goal_relative:
            raise ValueError(
                f"slot_order={slot_order!r} needs goal_relative=True (the prompt points it orders by)"
            )
        self.slot_order = slot_order
        if goal_relative and ee_relative_scale_m is None:
            raise ValueError("goal_relative=True needs ee_relative_scale_m (the offsets' length scale)")
        self.goal_relative = bool(goal_relative)
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
        self.layout = layout
        if min(hidden_dim, out_dim) <= 0:
            raise ValueError(f"hidden_dim and out_dim must be positive, got {(hidden_dim, out_dim)}")
        if ee_relative_scale_m is not None and not ee_relative_scale_m > 0:
            raise ValueError(f"ee_relative_scale_m must be > 0 or None, got {ee_relative_scale_m!r}")
        self.ee_relative_scale_m = None if ee_relative_scale_m is None else float(ee_relative_scale_m)
        bounds = np.array([workspace_x_m, workspace_y_m], dtype=np.float64)  # (2, 2)
        if bounds.shape != (2, 2) or not np.all(bounds[:, 1] > bounds[:, 0]):
            raise ValueError(
                f"workspace bounds must be (lo, hi) with hi > lo, got x={workspace_x_m}, y={workspace_y_m}"
            )
        tensors = camera_tensors(camera)  # the table camera's calibration
        for name, value in tensors.items():
            self.register_buffer(name, value)
        # (dx, dy) pixels are (dx / W, dy / H) normalized: the direction's y grows by W / H.
        self.aspect = float(_field(camera, "ref_width_px")) / float(_field(camera, "ref_height_px"))
        self.register_buffer("ws_mid", torch.tensor(bounds.mean(1), dtype=torch.float32))  # (2,)
        self.register_buffer("ws_half", torch.tensor((bounds[:, 1] - bounds[:, 0]) / 2, dtype=torch.float32))
        self.point_height_m = float(point_height_m)
        self._out_dim = out_dim
        self.num_features = (
            OBJECT_TOKEN_FEATURES + (2 if self.reads_raw_state else 0) + (4 if self.goal_relative else 0)
        )
        in_dim = self.num_features * (keys.MAX_OBJECTS if layout == "flat" else 1)
        self.mlp = nn.Sequential(
            nn.Linear(in_dim, hidden_dim),
            nn.GELU(),
            nn.Linear(hidden_dim, hidden_dim),
            nn.GELU(),
            nn.Linear(hidden_dim, out_dim),
            nn.LayerNorm(out_dim),
        )

    @property
    def reads_raw_state(self) -> bool:  # type: ignore[override]
        return self.ee_relative_scale_m is not None

    @property
    def reads_goal(self) -> bool:
        """True: ``forward`` takes the goal vector g (after null substitution) as well."""
        return self.goal_relative

    @property
    def episode_keys(self) -> tuple[str, ...]:
        """Per-episode batch entries ``forward`` reads besides the window (``keys.EPISODE_START_SOURCES``)."""
        return (keys.ENV_STATE_START,) if self.slot_order == "episode" else ()

    @property
    def tokens_per_step(self) -> int:
        return keys.MAX_OBJECTS if self.layout == "tokens" else 1

    def project(self, xy_m: Tensor) -> Tensor:
        """Normalized image coordinates (..., 2) of table points ``xy_m`` (..., 2) at ``point_height_m``."""
        z = torch.full_like(xy_m[..., :1], self.point_height_m)
        points = torch.cat([xy_m, z], dim=-1)
        return project_normalized(points, self.rot_cam_to_world, self.camera_pos_m, self.focal, self.centre)

    def back_project(self, uv: Tensor) -> Tensor:
        """Table points (..., 2) at ``point_height_m`` seen at normalized image coordinates ``uv`` (..., 2)
        (the inverse of ``project``)."""
        return back_project_normalized(
            uv, self.rot_cam_to_world, self.camera_pos_m, self.focal, self.centre, self.point_height_m
        )

    def prompt_points(self, goal: Tensor) -> tuple[Tensor, Tensor]:
        """(P1, P2) table points (B, 2) of a goal vector batch (B, 8); zero for the null goal."""
        if goal.dim() != 2 or goal.shape[-1] != GOAL_DIM:
            raise ValueError(f"goal must be (B, {GOAL_DIM}), got {tuple(goal.shape)}")
        u1, second = goal[:, 4:6], goal[:, 6:8]
        singulation = goal[:, 1 + task_index("singulation")] > 0.5
        step = second * second.new_tensor([1.0, self.aspect]) if self.pixel_direction else second
        u2 = torch.where(singulation[:, None], u1 + 0.1 * step, second)
        valid = (goal[:, 0] < 0.5).to(goal.dtype)[:, None]  # the null goal has no points
        return self.back_project(u1) * valid, self.back_project(u2) * valid

    def object_features(
        self,
        env_state: Tensor,
        ee_state: Tensor | None = None,
        goal: Tensor | None = None,
        frame: Tensor | None = None,
        start_state: Tensor | None = None,
    ) -> Tensor:
        """(B, T, MAX_OBJECTS * 4) poses in robot units [+ EE state (B, T, 7) in robot units]
        [+ goal vector (B, 8)] [+ task frames (B, 4)] [+ the episode's first poses (B, MAX_OBJECTS * 4),
        ``slot_order="episode"``] -> (B, T, MAX_OBJECTS, num_features) features."""
        b, t, d = env_state.shape
        if d != keys.ENV_STATE_DIM:
            raise ValueError(f"{keys.ENV_STATE!r} must have {keys.ENV_STATE_DIM} features, got {d}")
        obj = env_state.reshape(b, t, keys.MAX_OBJECTS, keys.OBJECT_FEATURES)
        xy, theta, present = obj[..., :2], obj[..., 2:3], obj[..., 3:4]

        def turn(vec: Tensor) -> Tensor:  # world offsets -> the task frame's axes (identity without one)
            return vec if frame is None else rotate_into(vec, frame)

        if frame is not None:
            if tuple(frame.shape) != (b, 4):
                raise ValueError(f"{keys.TASK_FRAME!r} must be ({b}, 4), got {tuple(frame.shape)}")
            theta = theta - frame_yaw(frame)[:, None, None, None]
        parts = [present, (xy - self.ws_mid) / self.ws_half, torch.cos(2 * theta), torch.sin(2 * theta)]
        parts.append(self.project(xy))
        if self.ee_relative_scale_m is not None:
            if ee_state is None or tuple(ee_state.shape) != (b, t, keys.STATE_DIM):
                got = None if ee_state is None else tuple(ee_state.shape)
                raise ValueError(
                    f"EE-relative object features need the raw EE state ({b}, {t}, {keys.STATE_DIM}) "
                    f"({keys.STATE_RAW!r}, passed by the policy), got {got}"
                )
            parts.append(turn(xy - ee_state[:, :, None, :2]) / self.ee_relative_scale_m)
        order = None
        if self.goal_relative:
            if goal is None:  # no prompt (goal-image conditioning): the null goal's zeros
                parts.append(torch.zeros_like(xy.repeat(1, 1, 1, 2)))
            else:
                if goal.shape[0] != b:
                    raise ValueError(f"goal must have {b} rows like the poses, got {tuple(goal.shape)}")
                valid = (goal[:, 0] < 0.5).to(xy.dtype)[:, None, None, None]
                points = self.prompt_points(goal.float())
                for point in points:
                    parts.append(turn(point[:, None, None, :] - xy) / self.ee_relative_scale_m * valid)
                if self.slot_order == "prompt":
                    order = prompt_slot_order(xy[:, -1], present[:, -1, :, 0], *points)
                elif self.slot_order == "episode":
                    if start_state is None or tuple(start_state.shape) != (b, keys.ENV_STATE_DIM):
                        got = None if start_state is None else tuple(start_state.shape)
                        raise ValueError(
                            f"slot_order='episode' needs {keys.ENV_STATE_START!r} ({b}, {keys.ENV_STATE_DIM}) "
                            f"(the episode's first poses), got {got}"
                        )
                    first = start_state.float().reshape(b, keys.MAX_OBJECTS, keys.OBJECT_FEATURES)
                    order = prompt_slot_order(first[..., :2], first[..., 3], *points)
        feats = torch.cat(parts, dim=-1) * present  # empty slots: all zeros
        if order is not None:
            index = order[:, None, :, None].expand(b, t, keys.MAX_OBJECTS, feats.shape[-1])
            feats = torch.gather(feats, 2, index)
        return feats

    def example_raw_inputs(
        self, batch_size: int, n_obs_steps: int, generator: torch.Generator
    ) -> dict[str, Tensor]:
        """``ENV_STATE`` ``(B, T, MAX_OBJECTS * 4)`` poses ``[x_m, y_m, theta_rad, present]`` in robot
        units inside the workspace, the first half of the slots present and the others all zero, as
        the environment leaves empty slots."""
        b, t, n, g = batch_size, n_obs_steps, keys.MAX_OBJECTS, generator
        xy = self.ws_mid.float() + self.ws_half.float() * (2 * torch.rand((b, t, n, 2), generator=g) - 1)
        theta = (2 * torch.rand((b, t, n, 1), generator=g) - 1) * torch.pi
        present = (torch.arange(n) < (n + 1) // 2).float().expand(b, t, n)[..., None]
        poses = torch.cat([xy, theta, torch.ones_like(theta)], dim=-1) * present
        return {keys.ENV_STATE: poses.reshape(b, t, n * 4)}

    def forward(self, batch: Mapping[str, Tensor], goal: Tensor | None = None) -> Tensor:
        return self.tokens(batch[keys.ENV_STATE].float(), batch, goal)

    def tokens(self, env_state: Tensor, batch: Mapping[str, Tensor], goal: Tensor | None = None) -> Tensor:
        """Tokens of the poses ``env_state`` (B, T, MAX_OBJECTS * 4) in robot units, with the raw EE
        state from ``batch`` where the features need it."""
        ee = batch.get(keys.STATE_RAW) if self.reads_raw_state else None
        start = batch.get(keys.ENV_STATE_START) if self.slot_order == "episode" else None
        feats = self.object_features(env_state, ee, goal, batch.get(keys.TASK_FRAME), start)  # (B, T, N, F)
        if self.layout == "flat":
            return self.mlp(feats.flatten(2))  # (B, T, out_dim)
        return self.mlp(feats)  # (B, T, N, out_dim)
