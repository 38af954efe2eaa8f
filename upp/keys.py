"""Names and shapes shared by the simulator, the dataset, the policy and the export.

One place for the keys so that env observations, dataset columns and training batches agree
(they are the LeRobot v3 feature keys of docs/conventions.md, Dataset).

Environment observation (``PushEnv.reset/step``), one time step, numpy:
    IMAGE_TABLE  (H, W, 3) uint8        table camera (default 240 x 320)
    IMAGE_WRIST  (H, W, 3) uint8        wrist camera
    STATE        (7,) float32           EE pose [x, y, z, qw, qx, qy, qz], m, world frame

Training / inference batch (torch, B = batch, T_obs past steps ending at the current one):
    IMAGE_TABLE  (B, T_obs, 3, H, W) uint8
    IMAGE_WRIST  (B, T_obs, 3, H, W) uint8
    STATE        (B, T_obs, 7) float32
    ENV_STATE    (B, T_obs, MAX_OBJECTS * 4) float32  per object [x_m, y_m, theta_rad, present]
                                        (one step: env_state_vector(object_poses))
    GOAL         (B, 8) float32         prompt goal vector (upp.prompt), the null goal allowed
    GOAL_IMAGE   (B, 3, H, W) uint8     goal-image conditioning (an episode's last table frame)
    ACTION       (B, T_pred, 7) float32 actions a_t .. a_{t+T_pred-1}; a_t is the pose commanded
                                        after observing o_t (robot units, same form as STATE)
    ACTION_IS_PAD (B, T_pred) bool      True where the window ran past the episode's end
    TASK_INDEX   (B,) int64             index into upp.prompt.TASKS

Images stay uint8 until the policy converts them (``/ 255``) on its device.
"""

from __future__ import annotations

import numpy as np

IMAGE_TABLE = "observation.images.table"
IMAGE_WRIST = "observation.images.wrist"
CAMERAS: tuple[str, ...] = (IMAGE_TABLE, IMAGE_WRIST)
STATE = "observation.state"
ENV_STATE = "observation.environment_state"
PROMPT = "observation.prompt"  # dataset column: [u1x, u1y, u2x, u2y] pixels on the table image
GOAL = "goal"
GOAL_IMAGE = "observation.images.goal"
ACTION = "action"
ACTION_IS_PAD = "action_is_pad"
TASK_INDEX = "task_index"
# Statistics entry (not a batch key): actions in the chunk-relative frame of the policy's
# ``action_frame="relative"``, i.e. a_{t+k} with its position minus the current EE position q_t.
ACTION_RELATIVE = "action.relative"
# Internal batch key (never stored in a dataset): the policy's un-normalized copy of the STATE
# window, handed to encoders that compare object poses with the EE in robot units
# (``upp.models.object_encoder.ObjectTokenEncoder(ee_relative_scale_m=...)``).
STATE_RAW = "observation.state.raw"
# Internal batch key: the task frame of each row's prompt (B, 4) [origin_x_m, origin_y_m, cos phi,
# sin phi], set by the policy with ``action_frame="task"`` (``upp.models.task_frame``).
TASK_FRAME = "task_frame"
# Per-episode batch key (B, ENV_STATE_DIM): the ENV_STATE of the episode's first frame, for encoders
# that fix an object order at the episode's start (``ObjectTokenEncoder(slot_order="episode")``).
# Datasets need not store it: the window dataset takes it from each episode's first row, the
# receding-horizon controller from the first observation after a reset.
ENV_STATE_START = "observation.environment_state.start"
EPISODE_START_SOURCES = {ENV_STATE_START: ENV_STATE}
"""Each per-episode start key -> the per-step key whose first value it holds."""
POSITION_DIMS = 3  # x, y, z lead STATE and ACTION

STATE_DIM = 7
ACTION_DIM = 7
MAX_OBJECTS = 6
OBJECT_FEATURES = 4  # x_m, y_m, theta_rad, present
ENV_STATE_DIM = MAX_OBJECTS * OBJECT_FEATURES
FPS = 10


def env_state_vector(poses: np.ndarray) -> np.ndarray:
    """``observation.environment_state`` (MAX_OBJECTS * 4,) float32: per object [x_m, y_m,
    theta_rad, present], zero-padded to ``MAX_OBJECTS``."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3), got {poses.shape}")
    if len(poses) > MAX_OBJECTS:
        raise ValueError(f"a scene has at most {MAX_OBJECTS} objects for the dataset, got {len(poses)}")
    out = np.zeros((MAX_OBJECTS, OBJECT_FEATURES), dtype=np.float32)
    out[: len(poses), :3] = poses
    out[: len(poses), 3] = 1.0
    return out.reshape(-1)
