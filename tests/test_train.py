"""train() on the real composed config tree, shrunk: smoke run, checkpoints, exact resume."""

from __future__ import annotations

import math
from pathlib import Path
from typing import ClassVar

import lightning as L
import pytest
import torch
from omegaconf import open_dict

from tests.hydra_utils import compose_config
from upp.checkpoint import load_policy
from upp.policy import Policy
from upp.train import train

TINY = ["experiment=tiny", "trainer.enable_progress_bar=false"]


def test_fast_dev_run_smoke(tmp_path: Path):
    cfg = compose_config("train", [*TINY, "debug=fdr"], output_dir=tmp_path)
    metrics = train(cfg)
    assert math.isfinite(metrics["train/loss"]) and math.isfinite(metrics["val/loss"])
    assert metrics["global_step"] == 1


def _run(tmp_path: Path, name: str, extra: list[str]) -> tuple[dict, Path]:
    out = tmp_path / name
    # 32 samples / batch 8 = 4 steps per epoch; the schedule is fixed at 8 steps for every run.
    cfg = compose_config(
        "train",
        [*TINY, "logger=csv", "data.train_size=32", "optim.scheduler.total_steps=8", *extra],
        output_dir=out,
    )
    return train(cfg), out


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, map_location="cpu", weights_only=False)["state_dict"]


def test_resume_continues_exactly(tmp_path: Path):
    """Two epochs straight == one epoch, stop, resume from last.ckpt for the second (bit for bit)."""
    epochs = ["trainer.max_steps=-1"]
    straight, _ = _run(tmp_path, "straight", [*epochs, "trainer.max_epochs=2"])
    first, _ = _run(tmp_path, "first", [*epochs, "trainer.max_epochs=1"])
    assert first["global_step"] == 4 and first["last_checkpoint"]
    resumed, _ = _run(
        tmp_path, "resumed", [*epochs, "trainer.max_epochs=2", f"ckpt_path={first['last_checkpoint']}"]
    )
    assert resumed["global_step"] == 8
    a, b = _weights(Path(straight["last_checkpoint"])), _weights(Path(resumed["last_checkpoint"]))
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=f"{k} differs after resume")
    assert resumed["train/loss"] == straight["train/loss"]


class LossRecorder(L.Callback):
    """Per-step training losses by global step (after the step), into ``LOSSES[name]``."""

    LOSSES: ClassVar[dict[str, dict[int, float]]] = {}

    def __init__(self, name: str) -> None:
        self.losses = self.LOSSES.setdefault(name, {})

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.losses[trainer.global_step] = float(outputs["loss"])


def _recorded_run(tmp_path: Path, name: str, extra: list[str]) -> tuple[dict, Path, dict[int, float]]:
    """A 10-step schedule with per-step losses recorded and, every 3 steps, a checkpoint written at
    the end of the training batch (mid-epoch: 4 steps per epoch)."""
    out = tmp_path / name
    cfg = compose_config(
        "train",
        # CSV only: this checks the loop, not the logger (wandb's offline service is exercised once,
        # in a subprocess with a time bound: test_wandb_offline_run_is_written).
        [*TINY, "logger=csv", "data.train_size=32", "optim.scheduler.total_steps=10", *extra],
        output_dir=out,
    )
    with open_dict(cfg):
        cfg.callbacks.record = {"_target_": f"{__name__}.LossRecorder", "name": str(out)}
        cfg.callbacks.every_3 = {
            "_target_": "lightning.pytorch.callbacks.ModelCheckpoint",
            "dirpath": str(out / "checkpoints"),
            "filename": "batch_end_{step:02d}",
            "auto_insert_metric_name": False,
            "every_n_train_steps": 3,
            "save_top_k": -1,
        }
    return train(cfg), out, LossRecorder.LOSSES[str(out)]


@pytest.fixture(scope="module")
def straight_and_interrupted(tmp_path_factory) -> tuple[Path, dict, dict[int, float], Path]:
    tmp = tmp_path_factory.mktemp("resume")
    straight, _, losses = _recorded_run(tmp, "straight", ["trainer.max_steps=10"])
    _, first, _ = _recorded_run(tmp, "first", ["trainer.max_steps=6"])
    return tmp, straight, losses, first / "checkpoints"


@pytest.mark.parametrize(
    "checkpoint",
    [
        "batch_end_03.ckpt",  # mid-epoch, written at a training batch's end (EMA of that step included)
        "step_0000004.ckpt",  # the epoch-end validation checkpoint (what a killed run resumes from)
        "last.ckpt",  # written when the run stopped at max_steps, in the middle of its second epoch
    ],
)
def test_resume_from_any_checkpoint_continues_exactly(straight_and_interrupted, checkpoint: str):
    """Stop after 6 of 10 steps, resume from a checkpoint at step 3, 4 or 6: every later step has
    the same training loss bit for bit, and the weights (EMA included) end the same."""
    tmp, straight, straight_losses, ckpts = straight_and_interrupted
    step = torch.load(ckpts / checkpoint, map_location="cpu", weights_only=False)["global_step"]
    assert step == {"batch_end_03.ckpt": 3, "step_0000004.ckpt": 4, "last.ckpt": 6}[checkpoint]
    resumed, _, losses = _recorded_run(
        tmp, f"resumed_{step}", ["trainer.max_steps=10", f"ckpt_path={ckpts / checkpoint}"]
    )
    assert resumed["global_step"] == 10 and sorted(losses) == list(range(step + 1, 11))
    assert {s: straight_losses[s] for s in losses} == losses
    a, b = _weights(Path(straight["last_checkpoint"])), _weights(Path(resumed["last_checkpoint"]))
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=f"{k} differs after resume")
    assert resumed["val/loss"] == straight["val/loss"]


def test_checkpoint_rebuilds_the_ema_policy(tmp_path: Path):
    metrics, _ = _run(tmp_path, "run", ["trainer.max_steps=4"])
    ckpt = Path(metrics["last_checkpoint"])
    assert not list(ckpt.parent.glob("*.tmp")), "atomic save left a temporary file"
    policy, cfg = load_policy(ckpt)
    assert cfg["shape"]["image_height"] == 48
    state = _weights(ckpt)
    ema = {k.removeprefix("ema.module."): v for k, v in state.items() if k.startswith("ema.module.")}
    for k, v in policy.state_dict().items():
        torch.testing.assert_close(v, ema[k])
    raw, _ = load_policy(ckpt, use_ema=False)
    differs = any(not torch.equal(v, raw.state_dict()[k]) for k, v in policy.state_dict().items())
    assert differs, "EMA weights should differ from the raw weights after training"


def test_progress_lines_for_batch_jobs(tmp_path: Path, caplog):
    cfg = compose_config(
        "train",
        [
            *TINY,
            "logger=csv",
            "data.train_size=32",
            "trainer.max_steps=4",
            "callbacks.progress_log.every_n_steps=2",
        ],
        output_dir=tmp_path,
    )
    with caplog.at_level("INFO", logger="upp.progress"):
        train(cfg)
    lines = [r.getMessage() for r in caplog.records if r.name == "upp.progress"]
    assert any(
        line.startswith("step 2/4  train/loss") and "samples/s" in line and "eta" in line for line in lines
    )
    assert any(line.startswith("step 4/4") for line in lines)
    assert any("val/loss" in line for line in lines)


def test_bf16_autocast_trains(tmp_path: Path):
    cfg = compose_config("train", [*TINY, "debug=fdr", "trainer.precision=bf16-mixed"], output_dir=tmp_path)
    metrics = train(cfg)
    assert math.isfinite(metrics["train/loss"])


def test_last_checkpoint_holds_the_final_step_even_mid_epoch(tmp_path: Path):
    """max_steps=6 stops in the middle of the second 4-step epoch: last.ckpt is step 6, not 4, and
    the monitored best checkpoint is kept beside it."""
    metrics, out = _run(tmp_path, "run", ["trainer.max_steps=6"])
    last = torch.load(metrics["last_checkpoint"], map_location="cpu", weights_only=False)
    assert metrics["global_step"] == 6 and last["global_step"] == 6
    assert Path(metrics["best_checkpoint"]).name.startswith("step_")
    assert sorted(p.name for p in (out / "checkpoints").glob("last*")) == ["last.ckpt"]


def _nan_loss_when(monkeypatch, bad) -> None:
    """Make ``Policy.forward`` return a NaN loss on the calls for which ``bad(policy)`` is true."""
    forward = Policy.forward

    def nan_forward(self, batch):
        loss, info = forward(self, batch)
        return (loss * math.nan, info) if bad(self) else (loss, info)

    monkeypatch.setattr(Policy, "forward", nan_forward)


def test_a_nan_train_loss_stops_the_run_without_a_checkpoint_after_it(tmp_path: Path, monkeypatch):
    """NaN at step 5 (after the step-4 checkpoints): the run raises naming train/loss and the step,
    and neither a "best" nor a final last.ckpt is written with it."""
    calls = {"train": 0}

    def at_step_5(policy) -> bool:
        if not policy.training:
            return False
        calls["train"] += 1
        return calls["train"] == 6

    _nan_loss_when(monkeypatch, at_step_5)
    with pytest.raises(FloatingPointError, match=r"train/loss is nan at global step 5 \(epoch 1, batch 1\)"):
        _run(tmp_path, "run", ["trainer.max_steps=8"])
    ckpts = tmp_path / "run" / "checkpoints"
    assert sorted(p.name for p in ckpts.iterdir()) == ["last.ckpt", "step_0000004.ckpt"]
    assert torch.load(ckpts / "last.ckpt", map_location="cpu", weights_only=False)["global_step"] == 4


def test_a_nan_val_loss_stops_the_run_before_it_can_be_best(tmp_path: Path, monkeypatch):
    _nan_loss_when(monkeypatch, lambda policy: not policy.training)  # the EMA copy validates
    with pytest.raises(FloatingPointError, match=r"val/loss is nan at global step 4 \(epoch 0, batch 0\)"):
        _run(tmp_path, "run", ["trainer.max_steps=8"])
    ckpts = tmp_path / "run" / "checkpoints"
    assert not ckpts.exists() or not list(ckpts.iterdir())


def test_init_weights_starts_from_a_trained_policy(tmp_path: Path):
    """Fine-tuning: the run's first weights (and EMA) are the source's EMA weights, normalization
    included; training then moves them; another architecture is refused by name."""
    from upp.train import build_module, load_init_weights

    source, _ = _run(tmp_path, "source", ["trainer.max_steps=4"])
    ckpt = source["last_checkpoint"]
    trained, _ = load_policy(ckpt)
    cfg = compose_config("train", [*TINY, "logger=csv", "data.train_size=32"], output_dir=tmp_path / "ft")
    module = build_module(cfg)
    fresh = {k: v.clone() for k, v in module.policy.state_dict().items()}
    load_init_weights(module, ckpt)
    for k, v in trained.state_dict().items():
        torch.testing.assert_close(module.policy.state_dict()[k], v, rtol=0, atol=0)
        torch.testing.assert_close(module.ema.module.state_dict()[k], v, rtol=0, atol=0)
    assert any(not torch.equal(fresh[k], v) for k, v in trained.state_dict().items())

    tuned, _ = _run(tmp_path, "tuned", ["trainer.max_steps=2", f"init_weights={ckpt}"])
    assert tuned["global_step"] == 2  # optimizer and step start afresh
    after = {k.removeprefix("policy."): v for k, v in _weights(Path(tuned["last_checkpoint"])).items()}
    moved = [
        k for k, v in trained.state_dict().items() if v.is_floating_point() and not torch.equal(after[k], v)
    ]
    assert moved, "fine-tuning did not change the weights"

    wider = compose_config(
        "train", [*TINY, "data.train_size=32", "model.denoiser.hidden_dim=48"], output_dir=tmp_path / "w"
    )
    with pytest.raises(ValueError, match="does not fit this run's model"):
        load_init_weights(build_module(wider), ckpt)
