"""Resample a dataset recorded at another frame rate onto the policy's control rate (10 Hz).

The policy's windows are defined in control steps (T_obs = 2 observations 0.1 s apart, T_pred = 16
actions covering 1.6 s at 10 Hz; ``keys.FPS``). A dataset at ``fps`` > 10 is read on a 10 Hz
timeline instead of frame by frame, so that a window spans the same seconds whatever the recording
rate:

- control step ``k`` of an episode sits at ``t_k = k / 10`` s (``k`` while ``t_k`` is inside the
  episode, whose last frame is at ``(L - 1) / fps``);
- images: the source frame nearest ``t_k`` (no blending of pixels);
- observed poses (state, object poses) at ``t_k``, interpolated between the two source frames
  around it (:func:`interpolate`): positions linearly, quaternions by spherical interpolation on the
  shorter arc, object angles along the shorter arc, presence flags from the nearer frame;
- actions: ``a_k`` is the pose commanded after observing ``o_k`` that the arm reaches at the next
  control step. At ``fps`` the recorded command at ``t`` targets ``t + 1 / fps``, so ``a_k`` is the
  recorded command at ``t_k + 1 / 10 - 1 / fps`` (interpolated; the episode's last command past the
  end). At ``fps = 10`` this is exactly the recorded action: nothing changes.

A dataset *slower* than the control rate is refused: upsampling would invent observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from upp import keys


@dataclass(frozen=True)
class Timeline:
    """Control-rate frames of every episode, located in the source dataset's frames.

    Rows are global (all episodes concatenated, as the dataset's ``index``); ``*_pos`` are
    fractional source rows (interpolated), ``image_rows`` whole ones.
    """

    fps: float  # the source's frame rate
    control_fps: float
    starts: np.ndarray  # (E,) first control row of each episode
    lengths: np.ndarray  # (E,) control steps per episode
    time_s: np.ndarray  # (N,) time of each control step in its episode
    obs_pos: np.ndarray  # (N,) fractional source row of the observation
    action_pos: np.ndarray  # (N,) fractional source row of the action
    image_rows: np.ndarray  # (N,) nearest source row of the images
    source_last_rows: np.ndarray  # (E,) each episode's last source row (its goal image)

    @property
    def identity(self) -> bool:
        return self.fps == self.control_fps


def control_timeline(
    starts: np.ndarray, lengths: np.ndarray, fps: float, control_fps: float = keys.FPS
) -> Timeline:
    """The control-rate timeline of episodes that start at source rows ``starts`` with ``lengths``
    frames recorded at ``fps``. Raises ValueError for ``fps < control_fps``."""
    if fps < control_fps:
        raise ValueError(
            f"the dataset is recorded at {fps:g} fps, below the policy's {control_fps:g} Hz control rate; "
            "upp resamples faster recordings down and never invents frames"
        )
    starts = np.asarray(starts, np.int64)
    lengths = np.asarray(lengths, np.int64)
    ratio = fps / control_fps  # source frames per control step
    times, obs, act, img, out_lengths = [], [], [], [], []
    for start, n in zip(starts, lengths, strict=True):
        k = np.arange(int(np.floor((n - 1) / ratio + 1e-9)) + 1)  # (K,)
        pos = k * fps / control_fps  # (K,) exact for integer and half-integer ratios
        last = float(n - 1)
        times.append(k / control_fps)
        obs.append(start + pos)
        act.append(start + np.minimum(pos + ratio - 1.0, last))
        img.append(start + np.minimum(np.floor(pos + 0.5 + 1e-9), last).astype(np.int64))
        out_lengths.append(len(k))
    out_lengths_a = np.asarray(out_lengths, np.int64)
    out_starts = np.concatenate([[0], np.cumsum(out_lengths_a)[:-1]]).astype(np.int64)
    return Timeline(
        float(fps),
        float(control_fps),
        out_starts,
        out_lengths_a,
        np.concatenate(times),
        np.concatenate(obs),
        np.concatenate(act),
        np.concatenate(img),
        starts + lengths - 1,
    )


def _around(values: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The source rows below and above each fractional row, and the weight of the upper one."""
    lo = np.floor(pos + 1e-9).astype(np.int64)
    w = np.clip(pos - lo, 0.0, 1.0)
    hi = np.where(w > 1e-9, np.minimum(lo + 1, len(values) - 1), lo)
    return lo, hi, w


def _slerp(qa: np.ndarray, qb: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) a fraction ``w`` (N,) of the way from ``qa`` to ``qb``, on the
    shorter arc (spherical; linear then normalized where the two nearly coincide)."""
    qa = qa / np.linalg.norm(qa, axis=1, keepdims=True)
    qb = qb / np.linalg.norm(qb, axis=1, keepdims=True)
    dot = np.sum(qa * qb, axis=1, keepdims=True)
    qb = np.where(dot < 0, -qb, qb)  # q and -q are the same rotation
    dot = np.clip(np.abs(dot), 0.0, 1.0)
    angle = np.arccos(dot)  # (N, 1)
    wc = w[:, None]
    near = angle < 1e-6
    sin = np.where(near, 1.0, np.sin(angle))
    ka = np.where(near, 1 - wc, np.sin((1 - wc) * angle) / sin)
    kb = np.where(near, wc, np.sin(wc * angle) / sin)
    q = ka * qa + kb * qb
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def interpolate(values: np.ndarray, pos: np.ndarray, kind: str) -> np.ndarray:
    """``values`` (N_src, D) at fractional rows ``pos`` (N,) -> (N, D) float32.

    ``kind``: ``"pose"`` (7-D EE pose: xyz linear, quaternion slerp), ``"objects"``
    (``keys.ENV_STATE`` layout: x, y linear, theta on the shorter arc, present from the nearer
    frame) or ``"linear"``. Rows at whole positions are returned exactly."""
    values = np.asarray(values, np.float64)
    lo, hi, w = _around(values, pos)
    a, b = values[lo], values[hi]  # (N, D)
    wc = w[:, None]
    if kind == "linear":
        out = a + wc * (b - a)
    elif kind == "pose":
        if values.shape[1] != keys.STATE_DIM:
            raise ValueError(f"pose interpolation needs {keys.STATE_DIM}-D poses, got {values.shape[1]}")
        out = a + wc * (b - a)
        out[:, 3:] = _slerp(a[:, 3:], b[:, 3:], w)
    elif kind == "objects":
        if values.shape[1] % keys.OBJECT_FEATURES:
            raise ValueError(
                f"object poses need a multiple of {keys.OBJECT_FEATURES} features, got {values.shape[1]}"
            )
        n_obj = values.shape[1] // keys.OBJECT_FEATURES
        a3 = a.reshape(len(a), n_obj, keys.OBJECT_FEATURES)
        b3 = b.reshape(len(b), n_obj, keys.OBJECT_FEATURES)
        w3 = w[:, None, None]
        out3 = a3 + w3 * (b3 - a3)
        turn = np.angle(np.exp(1j * (b3[..., 2] - a3[..., 2])))  # shorter arc, (-pi, pi]
        out3[..., 2] = a3[..., 2] + w[:, None] * turn
        out3[..., 3] = np.where(w[:, None] < 0.5, a3[..., 3], b3[..., 3])
        out = out3.reshape(len(a), -1)
    else:
        raise ValueError(f"kind must be one of ['pose', 'objects', 'linear'], got {kind!r}")
    return out.astype(np.float32)
