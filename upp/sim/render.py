"""Offscreen rendering of the two cameras, RGB and object segmentation, kept apart from physics.

The GL backend comes from ``MUJOCO_GL`` (``egl`` works on CPU here through Mesa; ``osmesa``
needs ``libosmesa6``). One ``mujoco.Renderer`` serves both cameras; it is released by ``close``.
"""

from __future__ import annotations

import contextlib
import functools

import mujoco
import numpy as np

from upp.sim.config import RenderConfig
from upp.sim.scene import SceneHandles

BACKGROUND = -1
"""Segmentation value of pixels that show no object."""


@functools.cache
def load_torchvision_ops_first() -> None:
    """Load torchvision's compiled ops before the first GL context of this process.

    Loaded after a Mesa EGL context exists, they crash the process (SIGSEGV; torchvision 0.29,
    Mesa llvmpipe: ``PushEnv().reset()`` then ``import torchvision.ops``). A process that renders
    may load a policy later (takeover collection, the prompt page, deployment, table cleaning),
    so every renderer loads them first (~2 s once; torch is already loaded by the env)."""
    with contextlib.suppress(ImportError):  # no torchvision: nothing can load them later either
        import torchvision.ops  # noqa: F401


class SceneRenderer:
    """Renders ``(H, W, 3) uint8`` images, ``(H, W)`` depth and ``(H, W) int16`` object-index masks of a model."""

    def __init__(
        self, model: mujoco.MjModel, handles: SceneHandles, width_px: int, height_px: int, cfg: RenderConfig
    ) -> None:
        load_torchvision_ops_first()
        self._renderer = mujoco.Renderer(model, height=height_px, width=width_px)
        # Scene flags persist across update_scene calls; multisampling is fixed by the model
        # (visual/quality/offsamples, see upp.sim.scene).
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(cfg.shadows)
        self._handles = handles
        # Geom id -> object index (or BACKGROUND), for segmentation renders.
        self._geom_to_object = np.full(model.ngeom + 1, BACKGROUND, dtype=np.int16)
        self._geom_to_object[handles.object_geom] = np.arange(len(handles.object_geom), dtype=np.int16)

    def rgb(self, data: mujoco.MjData, camera: int) -> np.ndarray:
        """(H, W, 3) uint8 colour image from camera id ``camera``."""
        self._renderer.update_scene(data, camera=camera)
        return self._renderer.render()

    def depth(self, data: mujoco.MjData, camera: int) -> np.ndarray:
        """(H, W) float32 depth in m along the camera's optical axis (MuJoCo's linearised depth)."""
        return self._render_in_mode(data, camera, "depth").astype(np.float32)

    def segmentation(self, data: mujoco.MjData, camera: int) -> np.ndarray:
        """(H, W) int16 object index per pixel, ``BACKGROUND`` (-1) where no object is seen."""
        seg = self._render_in_mode(data, camera, "segmentation")
        ids, types = seg[..., 0], seg[..., 1]
        is_geom = (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids >= 0)
        out = np.full(ids.shape, BACKGROUND, dtype=np.int16)
        out[is_geom] = self._geom_to_object[ids[is_geom]]
        return out

    def _render_in_mode(self, data: mujoco.MjData, camera: int, mode: str) -> np.ndarray:
        """One render with ``depth`` or ``segmentation`` rendering switched on for it alone."""
        r = self._renderer
        getattr(r, f"enable_{mode}_rendering")()
        try:
            r.update_scene(data, camera=camera)
            return r.render()
        finally:
            getattr(r, f"disable_{mode}_rendering")()

    def close(self) -> None:
        self._renderer.close()
