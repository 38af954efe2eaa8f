"""scripts/bench_policy.py builds each preset's policy, runs every sampler on it and prints JSON."""

from __future__ import annotations

import importlib.util
import json

import pytest

from tests.conftest import REPO_ROOT
from tests.models.tiny import single_thread

# main() sets torch's thread count; the fixture restores it afterwards.
pytestmark = pytest.mark.usefixtures("single_thread")
_ = single_thread

spec = importlib.util.spec_from_file_location("bench_policy", REPO_ROOT / "scripts" / "bench_policy.py")
bench_policy = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench_policy)


def test_bench_runs_the_cpu_preset_and_reports_every_sampler(capsys):
    result = bench_policy.main(["--sizes", "cpu", "--repeats", "1", "--train-steps", "1"])
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(result))
    entry = result["sizes"]["cpu"]
    assert entry["overrides"] == ["experiment=cpu"]
    for name in ("fm_k5_cfg", "ddim_10_cfg", "ddpm_100_cfg"):
        assert entry[name] > 0
    lower = entry["lower_bound"]
    assert lower["total_s"] == pytest.approx(lower["encode_s"] + 5 * lower["denoiser_pass_2b_s"])
    assert entry["ddpm100_over_fm"] == pytest.approx(entry["ddpm_100_cfg"] / entry["fm_k5_cfg"])
    assert set(entry["targets"]) == {"fm_at_least_15x_faster_than_ddpm100", "fm_within_1.15x_of_lower_bound"}
    assert entry["train"]["samples_per_s"] > 0


def test_fake_stats_cover_every_preset_normalizer():
    for preset in ("tiny", "cpu", "paper"):
        policy, _ = bench_policy.build(bench_policy.size_overrides(preset))
        policy.set_normalization(bench_policy.fake_stats())  # raises KeyError naming a missing key
