"""Golden numerics: a tiny policy with committed weights gives its committed chunk, eager and
exported, on any CPU (relative float32 tolerance, tests/numeric.py). A change of the network, the
sampler, the normalization or a convention that moves the numbers fails here first; regenerate the
artifact (tests/golden/make_golden.py) only for a deliberate change."""

from __future__ import annotations

from pathlib import Path

import torch

from tests.golden.make_golden import ARTIFACT
from tests.models.tiny import tiny_policy
from tests.numeric import assert_close_f32
from upp.export import export_policy, load_exported


def _golden():
    golden = torch.load(ARTIFACT, map_location="cpu", weights_only=True)
    policy = tiny_policy(cfg_scale=5.0, randomize=False).eval()
    policy.load_state_dict(golden["state_dict"])
    return policy, golden


def test_the_tiny_policy_reproduces_its_committed_chunk():
    policy, golden = _golden()
    chunk = policy.predict_chunk(golden["batch"], golden["noise"])
    assert chunk.shape == golden["chunk"].shape == (1, 16, 7)
    assert_close_f32(chunk, golden["chunk"])


def test_its_export_reproduces_the_committed_chunk(tmp_path: Path):
    policy, golden = _golden()
    path = tmp_path / "golden.pt"
    export_policy(policy, golden["batch"], golden["noise"], path)
    module, meta = load_exported(path)
    names = [n for n in meta["inputs"] if n != "noise"]
    got = module(*(golden["batch"][n] for n in names), golden["noise"])
    assert_close_f32(got, golden["chunk"])
