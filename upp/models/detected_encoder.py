"""Object tokens from the table-camera image: a frozen block detector in front of the object-pose
encoder, so that a policy with the object encoder's features reads only images at run time.

The detector (:mod:`upp.models.detector`) is trained beforehand on the simulator's poses
(``scripts/train_detector.py``); here it is frozen. Each observation step's table image gives up to
``MAX_OBJECTS`` detections: their centres are back-projected onto the table through the same
calibration the encoder projects with, their angles and presence taken as detected, and the
result, shaped like ``ENV_STATE`` (slots in detection-score order, absent ones all zero), goes
through :class:`~upp.models.object_encoder.ObjectTokenEncoder`'s features and MLP unchanged. So an
object-pose policy's weights run camera-only with this encoder in place of its own
(``scripts/camera_policy.py``), and a policy can be trained on the detector's outputs.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from upp import keys
from upp.models.detector import BlockDetector
from upp.models.object_encoder import ObjectTokenEncoder


class DetectedObjectEncoder(ObjectTokenEncoder):
    """``IMAGE_TABLE`` ``(B, T, 3, H, W)`` uint8 -> detected poses -> object tokens.

    Args:
        detector: :class:`BlockDetector` constructor arguments (its ``config()``).
        detector_weights: a local file written by ``scripts/train_detector.py`` to load the detector
            from (None: the weights come with the policy's state dict, as in a checkpoint).
        **kwargs: :class:`ObjectTokenEncoder`'s arguments (calibration, features, layout).
    """

    def __init__(
        self,
        detector: Mapping[str, Any] | None = None,
        detector_weights: str | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if self.slot_order == "episode":
            raise ValueError(
                "slot_order='episode' keeps the env's object identities over an episode; a detector's "
                "slots have none (they come in score order each frame): use 'prompt' or 'env'"
            )
        self.detector = BlockDetector(**dict(detector or {}))
        if self.detector.max_objects > keys.MAX_OBJECTS:
            raise ValueError(
                f"detector.max_objects {self.detector.max_objects} exceeds keys.MAX_OBJECTS={keys.MAX_OBJECTS}"
            )
        if detector_weights is not None:
            path = Path(detector_weights)
            if not path.is_file():
                raise FileNotFoundError(
                    f"detector_weights {str(path)!r} does not exist (a local file is needed)"
                )
            blob = torch.load(path, map_location="cpu", weights_only=True)
            if blob.get("config") != self.detector.config():
                raise ValueError(
                    f"{path} holds a detector built with {blob.get('config')}, this encoder builds "
                    f"{self.detector.config()}: pass the file's config as `detector`"
                )
            self.detector.load_state_dict(blob["state_dict"])
        self.detector.requires_grad_(False).eval()

    @property
    def input_keys(self) -> tuple[str, ...]:
        return (keys.IMAGE_TABLE,)

    def train(self, mode: bool = True) -> DetectedObjectEncoder:
        super().train(mode)
        self.detector.eval()  # frozen
        return self

    def example_raw_inputs(
        self, batch_size: int, n_obs_steps: int, generator: torch.Generator
    ) -> dict[str, Tensor]:
        return {}  # images only: the exporter makes example images itself

    def detect(self, images: Tensor) -> Tensor:
        """``(B, T, 3, H, W)`` uint8 -> poses ``(B, T, MAX_OBJECTS * 4)`` ``[x_m, y_m, theta_rad,
        present]`` in robot units, absent slots all zero."""
        b, t = images.shape[:2]
        with torch.no_grad():
            uv, theta, score = self.detector.decode(self.detector(images.flatten(0, 1)))
        present = (score >= self.detector.score_threshold).to(uv.dtype)[..., None]  # (BT, K, 1)
        poses = (
            torch.cat([self.back_project(uv), theta[..., None], torch.ones_like(present)], dim=-1) * present
        )
        pad = keys.MAX_OBJECTS - poses.shape[1]
        if pad:
            poses = torch.cat([poses, poses.new_zeros(poses.shape[0], pad, keys.OBJECT_FEATURES)], dim=1)
        return poses.reshape(b, t, keys.ENV_STATE_DIM)

    def forward(self, batch: Mapping[str, Tensor], goal: Tensor | None = None) -> Tensor:
        return self.tokens(self.detect(batch[keys.IMAGE_TABLE]), batch, goal)
