"""Write the golden artifact of tests/golden/test_golden.py: a tiny policy's weights, one input
window, the noise and the chunk they give. Run from the repository root when a deliberate change
of the numerics (a new architecture, another convention) makes the old artifact wrong:

    python -m tests.golden.make_golden

and say in the commit why the chunk changed.
"""

from __future__ import annotations

from pathlib import Path

import torch

from tests.models.tiny import synthetic_batch, tiny_policy

ARTIFACT = Path(__file__).with_name("tiny_policy_chunk.pt")
INPUT_KEYS = ("observation.images.table", "observation.images.wrist", "observation.state", "goal")


def main() -> None:
    torch.set_num_threads(1)
    policy = tiny_policy(cfg_scale=5.0).eval()
    batch = {k: v for k, v in synthetic_batch(1, seed=5).items() if k in INPUT_KEYS}
    noise = torch.randn(1, policy.horizon, 7, generator=torch.Generator().manual_seed(5))
    chunk = policy.predict_chunk(batch, noise)
    torch.save({"state_dict": policy.state_dict(), "batch": batch, "noise": noise, "chunk": chunk}, ARTIFACT)
    print(f"wrote {ARTIFACT} ({ARTIFACT.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
