"""The shipped policies (upp/weights, made by scripts/ship_policy.py): each loads by its short name,
checkpoint and export, matches the sha256 in its golden.json, reproduces its recorded first chunk
within a relative float32 tolerance (tests/numeric.py) on any CPU, and its recorded outcome on a
few fixed episodes (chosen by the ship script among those whose outcome held under the native
kernels and ``ATEN_CPU_CAPABILITY=default`` and ``=avx2``; CI runs this file under both).

A deliberate change of the network, the sampler, the simulator or the evaluation that moves these
numbers must re-ship the policy (scripts/ship_policy.py) and say why in the commit.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from tests.numeric import assert_close_f32
from upp import weights
from upp.fileio import file_sha256

NAMES = weights.shipped_names()
DTYPES = {"torch.float32": torch.float32, "torch.uint8": torch.uint8, "torch.int64": torch.int64}


def test_the_trained_policy_is_shipped():
    assert "cpu_x3" in NAMES


@pytest.fixture(scope="module", params=NAMES)
def shipped(request: pytest.FixtureRequest) -> tuple[str, dict]:
    return request.param, weights.golden(request.param)


def test_its_files_are_the_recorded_ones_and_small(shipped):
    name, g = shipped
    folder = weights.shipped_dir(name)
    assert set(g["files"]) == {weights.CKPT_FILE, weights.EXPORT_FILE}
    for file, info in g["files"].items():
        path = folder / file
        assert path.stat().st_size == info["bytes"] <= weights.MAX_FILE_BYTES
        assert file_sha256(path) == info["sha256"], f"{path} is not the file golden.json records"
    assert (folder / weights.CARD_FILE).is_file()


def test_a_name_resolves_to_the_shipped_files_and_a_path_wins(shipped, tmp_path, monkeypatch):
    name, _ = shipped
    folder = weights.shipped_dir(name)
    assert weights.resolve_policy_path(name) == folder / weights.CKPT_FILE
    assert weights.resolve_policy_path(f"{name}.ckpt") == folder / weights.CKPT_FILE
    assert weights.resolve_policy_path(f"{name}.pt") == folder / weights.EXPORT_FILE
    monkeypatch.chdir(tmp_path)
    (tmp_path / f"{name}.pt").write_bytes(b"")
    assert weights.resolve_policy_path(f"{name}.pt") == Path(f"{name}.pt")  # an existing path wins


def test_an_unknown_name_lists_the_shipped_ones():
    with pytest.raises(FileNotFoundError, match=r"no shipped policy name.*cpu_x3.*NAME\.pt"):
        weights.resolve_policy_path("cpu_nonexistent")
    with pytest.raises(FileNotFoundError, match="does not exist and is not a shipped name"):
        weights.resolve_policy_path("outputs/missing/last.ckpt")
    from upp.runtime.loading import load_policy_file

    with pytest.raises(FileNotFoundError, match=r"shipped policies: .*cpu_x3"):
        load_policy_file("cpu_nonexistent.pt")


def test_the_listing_names_every_shipped_policy_with_its_figures(capsys):
    assert weights.main([]) == 0
    out = capsys.readouterr().out
    for name in NAMES:
        assert f"{name}: " in out and f"checkpoint={name}.pt" in out
    assert "displacement 15% [9, 23]" in out  # cpu_x3's Table I row


def _tensor(entry: dict) -> torch.Tensor:
    return torch.tensor(entry["values"], dtype=DTYPES.get(entry.get("dtype"), torch.float32)).reshape(
        entry["shape"]
    )


def _first_chunk_inputs(g: dict, policy) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """The recorded inputs: stored values, or the recipe's tensors checked against their sha256."""
    import hashlib

    from upp.export import example_batch

    recipe = example_batch(policy, batch_size=1, seed=0)
    batch = {}
    for key, entry in g["first_chunk"]["inputs"].items():
        if "values" in entry:
            batch[key] = _tensor(entry)
            assert_close_f32(recipe[key].float(), batch[key].float())  # the documented recipe
        else:
            digest = hashlib.sha256(recipe[key].contiguous().numpy().tobytes()).hexdigest()
            assert digest == entry["sha256"], f"example_batch no longer makes the recorded {key}"
            batch[key] = recipe[key]
    return batch, _tensor(g["first_chunk"]["noise"])


def test_checkpoint_and_export_load_by_name_and_give_the_recorded_first_chunk(shipped):
    from upp.checkpoint import load_policy
    from upp.runtime.loading import load_policy_file

    name, g = shipped
    policy, _ = load_policy(name)  # weights-only and through the allow-list
    batch, noise = _first_chunk_inputs(g, policy)
    expected = _tensor(g["first_chunk"]["chunk"])
    chunks = {}
    for file, stored in ((name, weights.CKPT_FILE), (f"{name}.pt", weights.EXPORT_FILE)):
        loaded = load_policy_file(file)
        assert loaded.describe["shipped"] == name
        assert loaded.describe["file_sha256"] == g["files"][stored]["sha256"]
        with torch.no_grad():
            chunks[file] = loaded.chunk_fn(batch, noise)
        assert_close_f32(chunks[file], expected)
    assert_close_f32(chunks[f"{name}.pt"], chunks[name])


@pytest.mark.parametrize("suffix", ["", ".pt"])
def test_the_recorded_outcome_of_its_fixed_episodes(shipped, suffix):
    from upp.eval.episodes import EpisodeSpec
    from upp.eval.run import env_config_for, rollout_suite
    from upp.runtime.guard import GuardConfig
    from upp.runtime.loading import load_policy_file
    from upp.sim.config import EnvConfig
    from upp.sim.env import ENV_VERSION

    name, g = shipped
    eps = g["episodes"]
    assert eps["env_version"] == ENV_VERSION, "the simulator changed: re-ship (scripts/ship_policy.py)"
    policy = load_policy_file(name + suffix)
    specs = [EpisodeSpec(e["setting"], e["seed"], e["prompt_kind"], group=e["group"]) for e in eps["records"]]
    _, records = rollout_suite(
        policy,
        env_config_for(EnvConfig(), policy.image_hw),
        specs,
        1,
        progress=False,
        noise_seed=eps["noise_seed"],
        guard=GuardConfig(),
    )
    got = [{"success": r["success"], "length": r["length"]} for r in records]
    want = [{"success": e["success"], "length": e["length"]} for e in eps["records"]]
    report = json.dumps({"episodes": [e["setting"] for e in eps["records"]], "got": got, "want": want})
    # The outcome must hold exactly; the length within a few ticks: a closed-loop rollout amplifies
    # float32 rounding, and a kernel path the record was not made on (AVX-512 where it was made on
    # AVX2, say) ends a successful episode a tick or two earlier or later.
    assert [g["success"] for g in got] == [w["success"] for w in want], report
    for g, w in zip(got, want, strict=True):
        assert abs(g["length"] - w["length"]) <= length_tolerance(w["length"]), report


def length_tolerance(length: int) -> int:
    """Ticks an episode of the golden record may end earlier or later on another CPU."""
    return max(2, round(0.1 * length))


def test_upp_eval_takes_a_shipped_name(tmp_path):
    """``upp-eval checkpoint=cpu_x3`` on one of its fixed episodes: the record and the JSON's policy."""
    from omegaconf import open_dict

    from tests.hydra_utils import compose_config
    from upp.eval.run import evaluate

    g = weights.golden("cpu_x3")
    episode = next(e for e in g["episodes"]["records"] if e["length"] <= 30)
    cfg = compose_config(
        "eval",
        ["checkpoint=cpu_x3", "n_envs=1", "videos_per_setting=0", f"seed_offset={episode['seed']}"],
        output_dir=tmp_path,
    )
    with open_dict(cfg):
        cfg.suite.episodes_per_setting = 1
        cfg.suite.settings = {episode["group"]: episode["setting"]}
    result = evaluate(cfg)
    assert result["policy"]["shipped"] == "cpu_x3"
    assert result["policy"]["file_sha256"] == g["files"]["policy.ckpt"]["sha256"]
    (record,) = result["episodes"]
    assert (record["success"], record["length"]) == (episode["success"], episode["length"])


def test_takeover_and_the_deploy_runner_take_a_shipped_name():
    import importlib.util

    from tests.conftest import REPO_ROOT
    from upp.collect.takeover import PolicyLeadIn, TakeoverConfig

    g = weights.golden("cpu_x3")
    lead_in = PolicyLeadIn(TakeoverConfig("cpu_x3"), (96, 128))
    assert lead_in.policy.describe["shipped"] == "cpu_x3"
    spec = importlib.util.spec_from_file_location(
        "deploy_exported", REPO_ROOT / "scripts" / "deploy_exported.py"
    )
    deploy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(deploy)
    out = deploy.main(["cpu_x3.pt", "--setting", "table1/singulation", "--seed", "46", "--time-limit", "2"])
    assert out["file_sha256"] == g["files"]["policy.pt"]["sha256"]


def test_upp_export_takes_a_shipped_name_and_writes_to_the_run_dir(tmp_path):
    from tests.hydra_utils import compose_config
    from upp.export import export_from_config

    cfg = compose_config("export", ["checkpoint=cpu_x3"], output_dir=tmp_path)
    result = export_from_config(cfg)
    assert Path(result["path"]) == tmp_path / "cpu_x3.pt" and (tmp_path / "cpu_x3.pt").is_file()
