"""A camera-only policy from an object-pose policy and a trained block detector.

The object-pose policy (``model/encoder=objects``: ObjectTokenEncoder) reads the simulator's object
poses; the composed one reads the table image instead: its encoder becomes a
:class:`~upp.models.detected_encoder.DetectedObjectEncoder` with the same calibration, features and
weights, and the detector's weights go into the checkpoint (self-contained: no detector path is
needed to load it). The detector may also be taken from another camera-only checkpoint (a shipped
one such as ``cpu_x3_36k_cam``), so that a new object-pose policy reads through an evaluated
detector. The checkpoint holds the EMA weights only, like a shipped one, and loads with
``upp-eval checkpoint=...``, ``upp-export`` and the runtime. Command: ``scripts/camera_policy.py``.
"""

from __future__ import annotations

import copy
from pathlib import Path

from upp.checkpoint import atomic_torch_save, load_checkpoint_file, load_policy
from upp.fileio import file_sha256
from upp.models.detector import BlockDetector
from upp.perception.training import load_detector
from upp.weights import resolve_policy_path

OBJECT_ENCODER = "upp.models.object_encoder.ObjectTokenEncoder"
DETECTED_ENCODER = "upp.models.detected_encoder.DetectedObjectEncoder"


def detector_of_camera_policy(path: str | Path) -> tuple[BlockDetector, dict]:
    """The block detector inside a camera-only checkpoint written by :func:`compose_camera_policy`
    (or a shipped one by name, e.g. ``cpu_x3_36k_cam``), rebuilt by :func:`upp.checkpoint.load_policy`:
    so that another object-pose policy can be put behind the same, already evaluated detector."""
    policy, cfg = load_policy(path)
    detector = getattr(policy.encoder, "detector", None)
    if not isinstance(detector, BlockDetector):
        raise ValueError(
            f"{str(path)!r} is not a camera-only policy (its encoder is "
            f"{cfg['model']['encoder'].get('_target_')!r}, expected {DETECTED_ENCODER!r}); pass a "
            "detector file from scripts/train_detector.py instead"
        )
    return detector, {"val": None, "from_camera_policy": str(path)}


def _detector(path: str | Path) -> tuple[BlockDetector, dict]:
    """A detector file (scripts/train_detector.py), else the detector of a camera-only checkpoint."""
    resolved = resolve_policy_path(path)
    if resolved.is_file() and resolved.suffix == ".ckpt":
        return detector_of_camera_policy(resolved)
    return load_detector(path)


def compose_camera_policy(policy_path: str | Path, detector_path: str | Path, out: str | Path) -> dict:
    """Write the camera-only checkpoint ``out``; returns what it records about its sources."""
    src = resolve_policy_path(policy_path)
    if not src.is_file():
        raise FileNotFoundError(f"policy checkpoint {str(src)!r} does not exist")
    ckpt = load_checkpoint_file(src)
    if not isinstance(ckpt, dict) or "upp_config" not in ckpt:
        raise ValueError(f"{src} is not a upp-train checkpoint")
    encoder = ckpt["upp_config"]["model"]["encoder"]
    if encoder.get("_target_") != OBJECT_ENCODER:
        raise ValueError(f"{src} has encoder {encoder.get('_target_')!r}; this needs {OBJECT_ENCODER!r}")
    detector, meta = _detector(detector_path)
    cfg = copy.deepcopy(ckpt["upp_config"])
    cfg["model"]["encoder"] = {**encoder, "_target_": DETECTED_ENCODER, "detector": detector.config()}
    cfg["task_name"] = f"{cfg.get('task_name', 'policy')}_camera"
    state = {k: v for k, v in ckpt["state_dict"].items() if k.startswith("ema.module.")}
    if not state:
        raise ValueError(f"{src} has no EMA weights (ema.module.*)")
    for k, v in detector.state_dict().items():
        state[f"ema.module.encoder.detector.{k}"] = v
    sources = {
        "policy": str(policy_path),
        "policy_sha256": file_sha256(src),
        "detector": str(detector_path),
        "detector_sha256": file_sha256(resolve_policy_path(detector_path)),
        "detector_val": meta.get("val"),
    }
    kept = {
        k: ckpt[k] for k in ("global_step", "epoch", "pytorch-lightning_version", "upp_policy") if k in ckpt
    }
    atomic_torch_save(
        {
            **kept,
            "state_dict": state,
            "upp_config": cfg,
            "upp_shipped": {"weights": "ema"},
            "upp_camera": sources,
        },
        out,
    )
    return sources
