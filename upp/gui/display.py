"""What the page shows: the env's two cameras rendered at the page's display size, and the bytes
of each frame as it travels over the websocket.

The env renders at the policy's image size (as upp-eval does, so the policy sees what it was
evaluated on); the page shows the same cameras at a display size of the same aspect ratio,
rendered again at that size (the cameras' intrinsics scale with the image, so it is the same
view, sharper), so that an operator clicks on a crisp image and pixel u on the page is pixel
``u * (policy size / display size)`` for the policy.
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np

from upp.sim.config import RenderConfig
from upp.sim.env import PushEnv
from upp.sim.scene import TABLE_CAMERA, WRIST_CAMERA

TABLE, WRIST = 0, 1
"""Camera tags: the first byte of a binary frame message."""
JPEG, PNG = 0, 1
"""Format tags: the second byte. Frames while a policy runs are JPEG; the still image the operator
clicks on is PNG (lossless: the page shows exactly what :mod:`upp.viz` drew)."""


def display_size(image_size: tuple[int, int], height_px: int) -> tuple[int, int]:
    """(width, height) of the page's images for a policy image of ``image_size = (width, height)``:
    ``height_px`` high, the width keeping the aspect ratio (ValueError when it would not be whole)."""
    w, h = image_size
    if height_px <= 0 or (w * height_px) % h:
        raise ValueError(
            f"display_height_px={height_px} must be positive and scale the {w}x{h} policy image to a "
            f"whole width (a multiple of {h // np.gcd(w, h)} keeps the aspect ratio exact)"
        )
    return (w * height_px // h, height_px)


class DisplayCameras:
    """Renders an env's table camera at ``size = (width, height)`` and its wrist camera at half
    that (the page shows it smaller); follows the env's model across resets (each builds a new one)."""

    def __init__(self, size: tuple[int, int], render: RenderConfig) -> None:
        self.size = (int(size[0]), int(size[1]))
        self.wrist_size = (max(2, self.size[0] // 4 * 2), max(2, self.size[1] // 4 * 2))  # half, even
        self._render_cfg = render
        self._model: mujoco.MjModel | None = None
        self._renderers: list[tuple[mujoco.Renderer, int]] = []

    def _bind(self, model: mujoco.MjModel) -> None:
        self.close()
        w, h = self.size
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), w)  # the offscreen buffer only
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), h)
        for name, (cw, ch) in ((TABLE_CAMERA, self.size), (WRIST_CAMERA, self.wrist_size)):
            renderer = mujoco.Renderer(model, height=ch, width=cw)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(self._render_cfg.shadows)
            self._renderers.append((renderer, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)))
        self._model = model

    def render(self, env: PushEnv) -> tuple[np.ndarray, np.ndarray]:
        """(table, wrist) images (H, W, 3) uint8 of the env's current state at the display sizes."""
        if env.model is not self._model:
            self._bind(env.model)
        out = []
        for renderer, cam in self._renderers:
            renderer.update_scene(env.data, camera=cam)
            out.append(renderer.render())
        return out[0], out[1]

    def close(self) -> None:
        for renderer, _ in self._renderers:
            renderer.close()
        self._renderers, self._model = [], None


def encode_frame(camera: int, image: np.ndarray, fmt: int, jpeg_quality: int = 90) -> bytes:
    """One binary websocket message: camera tag, format tag, then the encoded RGB ``image``."""
    bgr = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR)
    if fmt == PNG:
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise RuntimeError(f"could not encode a {image.shape} frame")
    return bytes([camera, fmt]) + buf.tobytes()
