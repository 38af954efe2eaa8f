"""What one demonstration is before it is written: numpy arrays keyed by feature, plus its task.

Also :func:`push_features`, the LeRobot feature spec of upp's pushing datasets (keys from
``upp.keys``), and :func:`validate_episode`, which checks an episode against any feature spec.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from upp import keys
from upp.prompt import Prompt

MetadataValue = int | float | str | bool

POSE_NAMES = ["x_m", "y_m", "z_m", "qw", "qx", "qy", "qz"]
_PROMPT_NAMES = ["u1x_px", "u1y_px", "u2x_px", "u2y_px"]
_NUMERIC_DTYPES = {"float32", "float64", "int64", "int32", "bool"}


def push_features(
    table_hw: tuple[int, int] = (240, 320),
    wrist_hw: tuple[int, int] = (240, 320),
    prompt_image_size: tuple[int, int] | None = None,
) -> dict[str, dict]:
    """The feature spec of upp's datasets (LeRobot ``info.json["features"]`` without the default
    columns). ``prompt_image_size = (width, height)`` of the image the prompt pixels refer to
    (default: the table camera's) is recorded in ``features["observation.prompt"]["info"]``."""
    if prompt_image_size is None:
        prompt_image_size = (table_hw[1], table_hw[0])

    def camera(hw: tuple[int, int]) -> dict:
        return {
            "dtype": "video",
            "shape": [int(hw[0]), int(hw[1]), 3],
            "names": ["height", "width", "channels"],
        }

    env_names = [
        f"obj{i}_{f}" for i in range(keys.MAX_OBJECTS) for f in ("x_m", "y_m", "theta_rad", "present")
    ]
    return {
        keys.IMAGE_TABLE: camera(table_hw),
        keys.IMAGE_WRIST: camera(wrist_hw),
        keys.STATE: {"dtype": "float32", "shape": [keys.STATE_DIM], "names": list(POSE_NAMES)},
        keys.ACTION: {"dtype": "float32", "shape": [keys.ACTION_DIM], "names": list(POSE_NAMES)},
        keys.ENV_STATE: {"dtype": "float32", "shape": [keys.ENV_STATE_DIM], "names": env_names},
        keys.PROMPT: {
            "dtype": "float32",
            "shape": [4],
            "names": list(_PROMPT_NAMES),
            "info": {
                "image_width_px": int(prompt_image_size[0]),
                "image_height_px": int(prompt_image_size[1]),
            },
        },
    }


@dataclass
class Episode:
    """One episode: ``data[key]`` is a (T, *shape) array for every feature of the dataset (cameras
    (T, H, W, 3) uint8 RGB). ``task`` becomes the LeRobot task string (for upp: the skill name).
    ``scene_seed`` identifies the scene (resume skips seeds already recorded); ``metadata`` holds
    extra per-episode scalars, stored as ``upp/<name>`` columns of meta/episodes. When
    ``prompt_image_size`` is given, the writer checks it against the size the dataset records."""

    task: str
    data: dict[str, np.ndarray]
    scene_seed: int | None = None
    metadata: dict[str, MetadataValue] = field(default_factory=dict)
    prompt_image_size: tuple[int, int] | None = None  # (width, height) the prompt pixels refer to

    @property
    def length(self) -> int:
        lengths = {len(v) for v in self.data.values()}
        if len(lengths) != 1:
            raise ValueError(
                f"episode features have different lengths: { {k: len(v) for k, v in self.data.items()} }"
            )
        return lengths.pop()

    @classmethod
    def push(
        cls,
        prompt: Prompt,
        *,
        table: np.ndarray,
        wrist: np.ndarray,
        state: np.ndarray,
        action: np.ndarray,
        env_state: np.ndarray,
        scene_seed: int | None = None,
        metadata: Mapping[str, MetadataValue] | None = None,
    ) -> Episode:
        """A pushing episode with upp's keys. Images (T, H, W, 3) uint8; state, action (T, 7);
        env_state (T, MAX_OBJECTS * 4). The prompt (one per episode) is stored on every frame."""
        t = len(state)
        prompt_px = np.array([*prompt.u1, *prompt.u2], dtype=np.float32)  # (4,)
        return cls(
            task=prompt.task,
            data={
                keys.IMAGE_TABLE: np.asarray(table),
                keys.IMAGE_WRIST: np.asarray(wrist),
                keys.STATE: np.asarray(state, dtype=np.float32),
                keys.ACTION: np.asarray(action, dtype=np.float32),
                keys.ENV_STATE: np.asarray(env_state, dtype=np.float32),
                keys.PROMPT: np.broadcast_to(prompt_px, (t, 4)).copy(),
            },
            scene_seed=scene_seed,
            metadata=dict(metadata or {}),
            prompt_image_size=(int(prompt.image_size[0]), int(prompt.image_size[1])),
        )


def validate_episode(episode: Episode, features: Mapping[str, dict]) -> None:
    """Check that ``episode`` has exactly the non-default ``features`` with the right shapes and
    dtypes and finite values; raise ``ValueError`` naming the feature otherwise."""
    if not isinstance(episode.task, str) or not episode.task:
        raise ValueError(f"episode task must be a non-empty string, got {episode.task!r}")
    missing = sorted(set(features) - set(episode.data))
    extra = sorted(set(episode.data) - set(features))
    if missing or extra:
        raise ValueError(f"episode features do not match the dataset: missing {missing}, unexpected {extra}")
    n = episode.length
    if n == 0:
        raise ValueError("episode has no frames")
    for key, ft in features.items():
        x = episode.data[key]
        shape = tuple(ft["shape"])
        if ft["dtype"] in ("video", "image"):
            if x.dtype != np.uint8 or x.shape[1:] != shape:
                raise ValueError(
                    f"{key}: expected (T, {', '.join(map(str, shape))}) uint8, got {x.shape} {x.dtype}"
                )
            continue
        if ft["dtype"] not in _NUMERIC_DTYPES:
            raise ValueError(f"{key}: feature dtype {ft['dtype']!r} is not supported by this writer")
        want = shape if shape != (1,) else ()
        if x.shape[1:] != want and x.shape[1:] != shape:
            raise ValueError(f"{key}: expected shape (T, {', '.join(map(str, shape))}), got {x.shape}")
        if x.dtype.kind == "f" and not np.isfinite(x).all():
            bad = int(np.argwhere(~np.isfinite(x.reshape(n, -1)))[0, 0])
            raise ValueError(f"{key}: non-finite value at frame {bad}")
    if episode.prompt_image_size is not None and keys.PROMPT in features:
        info = features[keys.PROMPT].get("info", {})
        recorded = (info.get("image_width_px"), info.get("image_height_px"))
        if None not in recorded and tuple(episode.prompt_image_size) != recorded:
            raise ValueError(
                f"the prompt was clicked on a {episode.prompt_image_size[0]}x{episode.prompt_image_size[1]} "
                f"image but the dataset records prompts on {recorded[0]}x{recorded[1]} images; "
                "resize the prompt (Prompt.resized) first"
            )
    if episode.scene_seed is not None and not isinstance(episode.scene_seed, int | np.integer):
        raise ValueError(f"scene_seed must be an int or None, got {episode.scene_seed!r}")
    for name, value in episode.metadata.items():
        if not isinstance(value, int | float | str | bool | np.integer | np.floating):
            raise ValueError(
                f"metadata {name!r} must be a scalar (int, float, str, bool), got {type(value).__name__}"
            )
