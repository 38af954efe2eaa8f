"""Loading a checkpoint runs no code from it: pickled objects and foreign config targets are refused.

Every probe leaves a marker file if the crafted checkpoint's code ran. Torch's
``TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD=1`` (which flips ``torch.load``'s default to unpickling anything)
is set throughout, so each loader must ask for a weights-only load itself.
"""

from __future__ import annotations

import hashlib
import pathlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import torch

from tests.hydra_utils import compose_config
from upp import keys
from upp.checkpoint import AtomicCheckpointIO, load_policy
from upp.collect.takeover import PolicyLeadIn, TakeoverConfig
from upp.export import example_batch, export_from_config
from upp.runtime.loading import load_policy_file


@pytest.fixture(autouse=True)
def _torch_default_unpickles_anything(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")


class _TouchOnUnpickle:
    """Unpickling this touches ``marker`` (what a malicious checkpoint would do with os.system)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (pathlib.Path.touch, (self.marker,))


def _genuine(tiny_checkpoint: Path) -> dict[str, Any]:
    return torch.load(tiny_checkpoint, map_location="cpu", weights_only=True)


def _save(ckpt: dict[str, Any], path: Path) -> Path:
    torch.save(ckpt, path)
    return path


@pytest.fixture()
def pickled_code(tiny_checkpoint: Path, tmp_path: Path) -> tuple[Path, Path]:
    """(checkpoint, marker): a genuine checkpoint with one extra entry that runs code when unpickled."""
    marker = tmp_path / "pwned"
    ckpt = {**_genuine(tiny_checkpoint), "extra": _TouchOnUnpickle(marker)}
    return _save(ckpt, tmp_path / "crafted.ckpt"), marker


def _export(path: Path) -> Any:
    out = path.with_name("exported.pt")
    return export_from_config(compose_config("export", [f"checkpoint={path}", f"output={out}"], path.parent))


def _resume(path: Path) -> Any:
    from upp.train import train

    overrides = ["experiment=tiny", "trainer.max_steps=4", "trainer.enable_progress_bar=false", "logger=csv"]
    return train(compose_config("train", [*overrides, f"ckpt_path={path}"], output_dir=path.parent / "run"))


LOADERS: dict[str, Callable[[Path], Any]] = {
    "load_policy": load_policy,
    "load_policy_file": load_policy_file,
    "takeover": lambda p: PolicyLeadIn(TakeoverConfig(str(p)), (48, 64)),
    "upp-export": _export,
    "lightning_io": lambda p: AtomicCheckpointIO().load_checkpoint(p),
    "upp-train_resume": _resume,
}


@pytest.mark.parametrize("loader", LOADERS.values(), ids=LOADERS.keys())
def test_a_checkpoint_with_pickled_code_is_refused_unrun(loader, pickled_code: tuple[Path, Path]):
    path, marker = pickled_code
    with pytest.raises(ValueError, match="refused by the weights-only loader") as err:
        loader(path)
    assert repr(str(path)) in str(err.value) and "non-tensor objects" in str(err.value)
    assert not marker.exists(), "the checkpoint's code ran"


def _write_text(marker: Path) -> dict[str, Any]:
    path = {"_target_": "pathlib.Path", "_args_": [str(marker)]}
    return {"_target_": "pathlib.Path.write_text", "_args_": [path, "pwned"]}


def _open(marker: Path) -> dict[str, Any]:
    return {"_target_": "builtins.open", "_args_": [str(marker), "w"]}


def _upp_function(marker: Path) -> dict[str, Any]:
    # A function of upp is not a module either: this one writes any file.
    return {"_target_": "upp.fileio.atomic_write_text", "_args_": [str(marker), "pwned"]}


def _in_args(marker: Path) -> dict[str, Any]:
    return {"_target_": "upp.models.lowdim_encoder.LowDimEncoder", "_args_": [_open(marker)]}


def _escaped(marker: Path) -> str:
    # Resolving turns \${...} into a literal ${...}, which instantiate would then resolve itself.
    return "\\${oc.create:'{_target_: builtins.open, _args_: [" + str(marker) + ", w]}'}"


CRAFTED_CONFIGS = {  # id: (where in upp_config.model, entry, the refused path the error names)
    "model_write_text": (None, _write_text, "model._target_='pathlib.Path.write_text'"),
    "encoder_open": ("encoder", _open, "model.encoder._target_='builtins.open'"),
    "encoder_upp_function": (
        "encoder",
        _upp_function,
        "model.encoder._target_='upp.fileio.atomic_write_text'",
    ),
    "args_open": ("encoder", _in_args, "model.encoder._args_[0]._target_='builtins.open'"),
    "escaped_interpolation": ("encoder", _escaped, 'model.encoder="${oc.create:'),
}


@pytest.mark.parametrize("loader", [load_policy, load_policy_file], ids=["load_policy", "load_policy_file"])
@pytest.mark.parametrize("key, entry, refused", CRAFTED_CONFIGS.values(), ids=CRAFTED_CONFIGS.keys())
def test_a_config_target_outside_upp_is_refused_unrun(
    loader, key, entry, refused: str, tiny_checkpoint: Path, tmp_path: Path
):
    marker = tmp_path / "pwned"
    ckpt = _genuine(tiny_checkpoint)
    if key is None:
        ckpt["upp_config"]["model"] = entry(marker)
    else:
        ckpt["upp_config"]["model"][key] = entry(marker)
    path = _save(ckpt, tmp_path / "crafted.ckpt")
    with pytest.raises(ValueError) as err:
        loader(path)
    message = str(err.value)
    assert message.startswith(f"checkpoint {str(path)!r}: refusing") and refused in message
    assert not marker.exists(), "the checkpoint's config ran code"


def test_a_genuine_checkpoint_loads_as_before(tiny_checkpoint: Path, tmp_path: Path):
    """Round trip: the file, re-saved from its weights-only load, rebuilds the same sampler."""
    copy = _save(_genuine(tiny_checkpoint), tmp_path / "copy.ckpt")
    original, _ = load_policy(tiny_checkpoint)
    policy, cfg = load_policy(copy)
    assert cfg == _genuine(tiny_checkpoint)["upp_config"]
    batch = example_batch(policy, batch_size=2, seed=0)
    noise = torch.randn(2, policy.horizon, keys.ACTION_DIM, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        torch.testing.assert_close(policy.predict_chunk(batch, noise), original.predict_chunk(batch, noise))
    loaded = load_policy_file(copy)
    assert loaded.describe["file_sha256"] == hashlib.sha256(copy.read_bytes()).hexdigest()


def test_lightning_io_loads_a_genuine_training_checkpoint(tiny_checkpoint: Path):
    ckpt = AtomicCheckpointIO().load_checkpoint(tiny_checkpoint)
    assert {"state_dict", "optimizer_states", "loops", "upp_rng", "upp_config"} <= ckpt.keys()
    assert isinstance(ckpt["upp_rng"]["numpy"], dict)  # stored as plain types (upp.lit)
    with pytest.raises(ValueError, match="weights_only=False"):
        AtomicCheckpointIO().load_checkpoint(tiny_checkpoint, weights_only=False)


def test_upp_train_resumes_a_genuine_checkpoint(tiny_checkpoint: Path, tmp_path: Path):
    copy = _save(_genuine(tiny_checkpoint), tmp_path / "last.ckpt")
    assert _resume(copy)["global_step"] == 4


def test_export_records_the_sha256_of_the_written_file(tiny_checkpoint: Path, tmp_path: Path):
    path = _save(_genuine(tiny_checkpoint), tmp_path / "genuine.ckpt")
    result = _export(path)
    digest = hashlib.sha256(Path(result["path"]).read_bytes()).hexdigest()
    assert result["file_sha256"] == digest
    assert load_policy_file(result["path"]).describe["file_sha256"] == digest


def test_a_checkpoint_of_the_object_pose_preset_loads(tmp_path: Path):
    """The cpu preset's encoder config builds a camera calibration (upp.camera.CameraConfig): a
    plain-data config class the allow-list admits besides upp's modules."""
    from hydra.utils import instantiate

    from tests.hydra_utils import compose_config
    from upp.train import run_config

    cfg = compose_config("train", ["experiment=cpu"], output_dir=tmp_path)
    policy = instantiate(cfg.model)
    state = {f"ema.module.{k}": v for k, v in policy.state_dict().items()}
    path = _save({"upp_config": run_config(cfg), "state_dict": state}, tmp_path / "cpu.ckpt")
    loaded, _ = load_policy(path)
    assert type(loaded.encoder).__name__ == "ObjectTokenEncoder"
    torch.testing.assert_close(loaded.encoder.rot_cam_to_world, policy.encoder.rot_cam_to_world)
