"""Recording a deployed episode as a LeRobot v3 episode, with its prompt, as collection does.

:class:`EpisodeRecorder` keeps one frame per control tick (both images resized to the dataset's
size, the measured EE pose, the commanded pose, object poses where measured, zeros with
``present = 0`` otherwise) and commits them with :class:`upp.data.writer.LeRobotWriter` as one
episode: the prompt (moved to the recorded table image's size) on every frame, the task as the
LeRobot task string, the run's facts (outcome, safety counts, policy file) as episode metadata.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np

from upp import keys
from upp.data.episode import Episode, MetadataValue, push_features
from upp.data.video import VideoOptions
from upp.data.writer import LeRobotWriter
from upp.prompt import Prompt
from upp.robot.protocol import Observation


def resize_rgb(image: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """``image`` (H, W, 3) uint8 resized to ``hw`` = (height, width) (area filter when shrinking)."""
    h, w = int(hw[0]), int(hw[1])
    if image.shape[:2] == (h, w):
        return image
    shrink = image.shape[0] > h or image.shape[1] > w
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


class EpisodeRecorder:
    """Frames of one deployed episode, committed to a LeRobot v3 dataset at :meth:`save`.

    Args:
        root: the dataset folder (created, or resumed: episodes append).
        prompt: the episode's prompt, in pixels of the image it was clicked on.
        image_hw: (height, width) of the recorded camera frames.
        fps: the control rate.
        robot_type: stored in ``info.json``.
        video: encoder settings.
    """

    def __init__(
        self,
        root: str | Path,
        prompt: Prompt,
        image_hw: tuple[int, int],
        fps: int,
        robot_type: str,
        video: VideoOptions | None = None,
    ) -> None:
        self.root = Path(root)
        self.image_hw = (int(image_hw[0]), int(image_hw[1]))
        self.prompt = prompt.resized((self.image_hw[1], self.image_hw[0]))
        self.fps, self.robot_type, self.video = int(fps), robot_type, video
        self.frames: dict[str, list[np.ndarray]] = {
            k: [] for k in (*keys.CAMERAS, keys.STATE, keys.ACTION, keys.ENV_STATE)
        }
        if (self.root / "meta" / "info.json").exists():
            self._writer().close()  # an existing dataset must take these frames: checked before the run

    def _writer(self) -> LeRobotWriter:
        features = push_features(self.image_hw, self.image_hw, self.prompt.image_size)
        return LeRobotWriter(self.root, features, fps=self.fps, robot_type=self.robot_type, video=self.video)

    def __len__(self) -> int:
        return len(self.frames[keys.STATE])

    def add(self, obs: Observation, action: np.ndarray) -> None:
        """One tick: the observation the tick acted on and the pose commanded (the held pose on a hold)."""
        poses = obs.object_poses if obs.object_poses is not None else np.zeros((0, 3))
        self.frames[keys.IMAGE_TABLE].append(resize_rgb(obs.table, self.image_hw))
        self.frames[keys.IMAGE_WRIST].append(resize_rgb(obs.wrist, self.image_hw))
        self.frames[keys.STATE].append(np.asarray(obs.ee_pose, dtype=np.float32))
        self.frames[keys.ACTION].append(np.asarray(action, dtype=np.float32))
        self.frames[keys.ENV_STATE].append(keys.env_state_vector(poses))

    def save(self, metadata: Mapping[str, MetadataValue]) -> int | None:
        """Commit the frames as one episode (none recorded: nothing written); returns its index."""
        if not len(self):
            return None
        f = {k: np.stack(v) for k, v in self.frames.items()}
        episode = Episode.push(
            self.prompt,
            table=f[keys.IMAGE_TABLE],
            wrist=f[keys.IMAGE_WRIST],
            state=f[keys.STATE],
            action=f[keys.ACTION],
            env_state=f[keys.ENV_STATE],
            metadata=dict(metadata),
        )
        with self._writer() as writer:
            return writer.add_episode(episode)
