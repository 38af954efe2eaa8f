"""One episode run from the page, kept for download: an mp4 of what the page showed and a
LeRobot-v3 dataset of what the policy saw and did (prompt included), zipped.

Per tick the recorder keeps the observation the policy acted on, the command that left the motion
guard and the object poses, as :func:`upp.sim.experts.rollout.run_expert_episode` records a
demonstration, so a page episode is a dataset episode like any other (``upp-data check`` reads
it, ``upp-train data.extra_roots=[...]`` can train on it). The video shows the display-size
cameras with the prompt and the finger paths drawn (:func:`upp.viz.compose_frame`).
"""

from __future__ import annotations

import queue
import shutil
import threading
import zipfile
from pathlib import Path

import numpy as np

from upp import keys
from upp.data.episode import Episode, MetadataValue, push_features
from upp.data.writer import LeRobotWriter
from upp.fileio import atomic_path
from upp.prompt import Prompt
from upp.viz import EpisodeVideoWriter, compose_frame

VIDEO_NAME = "episode.mp4"
DATASET_DIR = "dataset"
DATASET_ZIP = "dataset.zip"
ROBOT_TYPE = "upp_sim_omy"
"""The robot type upp-collect records for the simulator (conf/collect.yaml)."""


class EpisodeRecorder:
    """Collects one episode in ``folder`` (created; it must not exist yet).

    Args:
        prompt: the env's prompt (policy image pixels), stored in the dataset.
        display_prompt: the same prompt on the display-size images, drawn on the video.
        fps: the control rate (dataset and video).
    """

    def __init__(self, folder: Path, prompt: Prompt, display_prompt: Prompt, fps: float) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=False)
        self.prompt, self.display_prompt, self.fps = prompt, display_prompt, float(fps)
        self._video = _VideoThread(self.folder / VIDEO_NAME, self.fps, display_prompt)
        self._buf: dict[str, list[np.ndarray]] = {
            k: [] for k in (keys.IMAGE_TABLE, keys.IMAGE_WRIST, keys.STATE, keys.ACTION, keys.ENV_STATE)
        }

    @property
    def length(self) -> int:
        """Ticks recorded (dataset frames)."""
        return len(self._buf[keys.ACTION])

    def add_view(self, table: np.ndarray, wrist: np.ndarray, fingers_px: np.ndarray) -> None:
        """One video frame: display-size images and the fingertips' display pixels (2, 2)."""
        self._video.add(table, wrist, np.asarray(fingers_px, dtype=np.float64))

    def add_step(self, obs: dict[str, np.ndarray], action: np.ndarray) -> None:
        """One dataset frame: the observation the policy acted on (with ``ENV_STATE``) and the
        command sent to the env."""
        for k in (keys.IMAGE_TABLE, keys.IMAGE_WRIST, keys.STATE, keys.ENV_STATE):
            self._buf[k].append(np.asarray(obs[k]))
        self._buf[keys.ACTION].append(np.asarray(action, dtype=np.float32))

    def finish(self, scene_seed: int, metadata: dict[str, MetadataValue]) -> dict[str, Path]:
        """Write the video and the zipped dataset; returns their paths (``video``, ``dataset``).
        An episode without ticks has a video of its first frame and no dataset."""
        files = {"video": self._video.close()}
        if self.length == 0:
            return files
        table = np.stack(self._buf[keys.IMAGE_TABLE])  # (T, H, W, 3)
        hw = (int(table.shape[1]), int(table.shape[2]))
        episode = Episode.push(
            self.prompt,
            table=table,
            wrist=np.stack(self._buf[keys.IMAGE_WRIST]),
            state=np.stack(self._buf[keys.STATE]),
            action=np.stack(self._buf[keys.ACTION]),
            env_state=np.stack(self._buf[keys.ENV_STATE]),
            scene_seed=int(scene_seed),
            metadata=metadata,
        )
        root = self.folder / DATASET_DIR
        features = push_features(table_hw=hw, wrist_hw=hw, prompt_image_size=self.prompt.image_size)
        with LeRobotWriter(root, features, fps=round(self.fps), robot_type=ROBOT_TYPE) as writer:
            writer.add_episode(episode)
        files["dataset"] = zip_folder(root, self.folder / DATASET_ZIP)
        return files

    def abort(self) -> None:
        """Drop everything (the folder included)."""
        self._video.abort()
        shutil.rmtree(self.folder, ignore_errors=True)


class _VideoThread:
    """Composes and encodes the video frames in a thread of its own, off the control loop's
    critical path (an H.264 frame of 1280 x 480 costs about as much as the rest of a tick)."""

    def __init__(self, path: Path, fps: float, prompt: Prompt) -> None:
        self._writer = EpisodeVideoWriter(path, fps=fps)
        self._prompt = prompt
        self._fingers: list[np.ndarray] = []  # (2, 2) left/right fingertip pixels per frame
        self._queue: queue.Queue[tuple[np.ndarray, np.ndarray, np.ndarray] | None] = queue.Queue(maxsize=64)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._encode, name="upp-gui-video", daemon=True)
        self._thread.start()

    def add(self, table: np.ndarray, wrist: np.ndarray, fingers_px: np.ndarray) -> None:
        if self._error is not None:
            raise RuntimeError(f"the episode video failed: {self._error}") from self._error
        self._queue.put((table, wrist, fingers_px))  # blocks when the encoder is 64 frames behind

    def _encode(self) -> None:
        while (item := self._queue.get()) is not None:
            if self._error is not None:
                continue  # drain: the failure is reported by add / close
            table, wrist, fingers = item
            try:
                self._fingers.append(fingers)
                paths = np.stack(self._fingers, axis=1)  # (2, T, 2)
                self._writer.add(compose_frame(table, wrist, self._prompt, (paths[0], paths[1])))
            except BaseException as err:
                self._error = err

    def _join(self) -> None:
        self._queue.put(None)
        self._thread.join()

    def close(self) -> Path:
        self._join()
        if self._error is not None:
            self._writer.abort()
            raise RuntimeError(f"the episode video failed: {self._error}") from self._error
        return self._writer.close()

    def abort(self) -> None:
        self._join()
        self._writer.abort()


def zip_folder(folder: Path, path: Path) -> Path:
    """``folder`` as a zip at ``path`` (written atomically), its files under ``folder.name/``."""
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as zf:
        for f in sorted(p for p in folder.rglob("*") if p.is_file()):
            zf.write(f, Path(folder.name) / f.relative_to(folder))
    return path
