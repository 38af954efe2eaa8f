"""upp-export on a real (tiny) checkpoint, and upp-eval of the exported file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.hydra_utils import compose_config
from upp import keys
from upp.checkpoint import load_policy
from upp.eval.run import evaluate
from upp.export import example_batch, export_from_config, exported_chunk_fn, load_exported
from upp.runtime.loading import load_policy_file
from upp.sim.config import EnvConfig


def test_export_matches_the_eager_policy(tiny_checkpoint: Path, tmp_path: Path):
    out = tmp_path / "policy.pt"
    cfg = compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    result = export_from_config(cfg)
    assert out.is_file() and result["parity_max_abs_err"] >= 0.0  # export_from_config checked parity
    module, meta = load_exported(out)
    policy, _ = load_policy(tiny_checkpoint)
    batch = example_batch(policy, batch_size=3, seed=5)
    noise = torch.randn(3, policy.horizon, keys.ACTION_DIM)
    names = [n for n in meta["inputs"] if n != "noise"]
    got = module(*(batch[n] for n in names), noise)
    torch.testing.assert_close(got, policy.predict_chunk(batch, noise), atol=1e-5, rtol=0)
    chunk = exported_chunk_fn(module, meta)(batch)
    assert chunk.shape == (3, policy.horizon, keys.ACTION_DIM) and torch.isfinite(chunk).all()


@pytest.mark.parametrize("encoder", ["objects_flat", "lowdim"])
def test_example_batch_of_a_low_dim_policy_exports(encoder: str):
    # The cpu preset's encoder reads object poses in robot units (no normalizer): upp-export's
    # example inputs must still be valid poses inside its workspace, with empty slots all zero.
    from tests.models.tiny import tiny_policy
    from upp.export import check_parity, export_policy

    policy = tiny_policy(encoder=encoder, action_frame="relative", cfg_scale=5.0)
    batch = example_batch(policy, batch_size=2, seed=3)
    poses = batch[keys.ENV_STATE].reshape(2, policy.n_obs_steps, keys.MAX_OBJECTS, 4)
    assert torch.isfinite(poses).all()
    if encoder == "objects_flat":
        present = poses[..., 3]
        assert (present[..., : keys.MAX_OBJECTS // 2] == 1).all() and (
            present[..., keys.MAX_OBJECTS // 2 :] == 0
        ).all()
        assert (poses[..., keys.MAX_OBJECTS // 2 :, :] == 0).all()
        lo, hi = (
            policy.encoder.ws_mid - policy.encoder.ws_half,
            policy.encoder.ws_mid + policy.encoder.ws_half,
        )
        xy = poses[..., : keys.MAX_OBJECTS // 2, :2]
        assert ((xy >= lo) & (xy <= hi)).all() and (poses[..., 2].abs() <= torch.pi).all()
    noise = torch.randn(2, policy.horizon, keys.ACTION_DIM)
    exported = export_policy(policy, batch, noise)
    check_parity(policy, exported, example_batch(policy, 3, seed=4), torch.randn(3, 16, 7))  # raises if off


def test_upp_eval_runs_an_exported_file(tiny_checkpoint: Path, tmp_path: Path):
    out = tmp_path / "policy.pt"
    export_from_config(
        compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    )
    cfg = compose_config(
        "eval",
        [
            f"checkpoint={out}",
            "eval/suite@suite=smoke",
            "suite.episodes_per_setting=1",
            "n_envs=1",
            "env.time_limit_s=0.5",
            "videos_per_setting=0",
        ],
        output_dir=tmp_path / "eval",
    )
    result = evaluate(cfg)
    assert set(result["summary"]) == {"displacement", "grouping", "singulation"}
    assert all(
        r["length"] <= EnvConfig(time_limit_s=0.5).max_ticks_for(r["task"]) for r in result["episodes"]
    )
    assert (tmp_path / "eval" / "eval_smoke.json").is_file() and (
        tmp_path / "eval" / "eval_smoke.md"
    ).is_file()


def _smoke_eval(path: Path, out: Path, *extra: str) -> list[dict]:
    overrides = [
        f"checkpoint={path}",
        "eval/suite@suite=smoke",
        "suite.episodes_per_setting=1",
        "n_envs=1",
        "env.time_limit_s=1.0",
        "videos_per_setting=0",
        *extra,
    ]
    return evaluate(compose_config("eval", overrides, output_dir=out))["episodes"]


def test_checkpoint_and_exported_file_evaluate_to_the_same_episodes(tiny_checkpoint: Path, tmp_path: Path):
    # The same noise seed after loading: the same sampler noise, so (with parity) the same rollouts,
    # although building the eager policy consumed random numbers that loading the file does not.
    out = tmp_path / "policy.pt"
    export_from_config(
        compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    )
    eager = _smoke_eval(tiny_checkpoint, tmp_path / "a", "noise_seed=3")
    exported = _smoke_eval(out, tmp_path / "b", "noise_seed=3")
    assert [r["length"] for r in eager] == [r["length"] for r in exported]
    for a, b in zip(eager, exported, strict=True):
        assert a["errors"].keys() == b["errors"].keys()
        for k in a["errors"]:
            assert a["errors"][k] == pytest.approx(b["errors"][k], abs=1e-4)
    saved = json.loads((tmp_path / "b" / "eval_smoke.json").read_text())
    assert saved["noise_seed"] == 3 and saved["env_version"] == 2


def test_eval_overrides_t_exec_for_both_file_kinds(tiny_checkpoint: Path, tmp_path: Path):
    out = tmp_path / "policy.pt"
    export_from_config(
        compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    )
    for path in (tiny_checkpoint, out):
        trained = load_policy_file(path)
        assert load_policy_file(path, n_action_steps=None).n_action_steps == trained.n_action_steps
        loaded = load_policy_file(path, n_action_steps=1)
        assert loaded.n_action_steps == 1 and loaded.describe["n_action_steps"] == 1
        with pytest.raises(ValueError, match="T_exec"):
            load_policy_file(path, n_action_steps=0)
        with pytest.raises(ValueError, match=f"T_pred={trained.horizon}"):
            load_policy_file(path, n_action_steps=trained.horizon + 1)


def _load_script(name: str):
    import importlib.util

    from tests.conftest import REPO_ROOT

    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_runtime_runs_an_exported_file_without_the_simulator_or_the_training_stack(
    tiny_checkpoint: Path, tmp_path: Path
):
    """What a robot-side process runs (upp.runtime: loading, controller, guard) needs torch and
    numpy, not MuJoCo, gymnasium, Lightning or Hydra."""
    import subprocess
    import sys

    out = tmp_path / "policy.pt"
    export_from_config(
        compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    )
    code = f"""
import sys
for name in ("mujoco", "gymnasium", "lightning", "hydra", "omegaconf", "upp.sim"):
    sys.modules[name] = None  # any import of these now fails
import numpy as np, torch
from upp.runtime.controller import env_tensor
from upp.runtime.guard import GuardConfig
from upp.runtime.loading import load_policy_file
p = load_policy_file({str(out)!r})
c = p.controller(1, "cpu", GuardConfig())
h, w = p.image_hw
c.reset(0, {{"goal": env_tensor("goal", np.eye(8, dtype=np.float32)[2])}}, noise_seed=0)
obs = {{"observation.images.table": np.zeros((1, h, w, 3), np.uint8),
       "observation.images.wrist": np.zeros((1, h, w, 3), np.uint8),
       "observation.state": np.array([[0.3, 0, 0.008, 1, 0, 0, 0]], np.float32)}}
acts = [c.act({{k: env_tensor(k, v) for k, v in obs.items()}})[0].numpy() for _ in range(10)]
assert all(a.shape == (7,) and np.isfinite(a).all() for a in acts)
print("ok", c.guard_report(0)["ticks"])
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("ok 10")


def test_deploy_script_runs_the_exported_file_in_push_env(tiny_checkpoint: Path, tmp_path: Path):
    out = tmp_path / "policy.pt"
    export_from_config(
        compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    )
    result = _load_script("deploy_exported").main(
        [str(out), "--time-limit", "0.5", "--setting", "table1/grouping"]
    )
    assert result["ticks"] == EnvConfig(time_limit_s=0.5).max_ticks_for("grouping")
    assert result["latency_ms"]["max"] > 0
    assert set(result["errors"]) == {"pair_distance_m", "angle_diff_rad"}
    assert result["guard"]["ticks"] == result["ticks"] and len(result["file_sha256"]) == 64


def test_deploy_runner_never_sends_nan_or_a_pose_outside_the_box(
    tiny_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):

    out = tmp_path / "policy.pt"
    export_from_config(
        compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    )
    from tests.runtime.wild import record_env_commands, wild_loader

    script = _load_script("deploy_exported")
    monkeypatch.setattr(script, "load_policy_file", wild_loader(script.load_policy_file))
    sent = record_env_commands(monkeypatch)
    result = script.main([str(out), "--time-limit", "0.5"])
    assert sent and all(np.isfinite(a).all() and 0.15 <= a[0] <= 0.45 and -0.30 <= a[1] <= 0.30 for a in sent)
    assert result["guard"]["rejected_nonfinite"] > 0 and result["guard"]["clipped_workspace"] > 0
