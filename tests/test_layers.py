"""The package's layers: loading and running a policy needs neither the simulator nor gymnasium."""

from __future__ import annotations

import subprocess
import sys


def test_policy_export_models_and_runtime_import_without_mujoco_or_gymnasium():
    code = (
        "import sys\n"
        "import upp.policy, upp.export, upp.models, upp.camera, upp.runtime.loading, upp.runtime.controller\n"
        "import upp.models.object_encoder, upp.models.image_encoder, upp.checkpoint\n"
        "loaded = sorted(m for m in ('mujoco', 'gymnasium') if m in sys.modules)\n"
        "print(loaded)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]", f"imported the simulator stack: {res.stdout}"
