"""A headless process renders without the user setting MUJOCO_GL (upp/__init__.py)."""

from __future__ import annotations

import os
import subprocess
import sys

_PROBE = (
    "import os, upp, mujoco\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"0.1\"/></worldbody></mujoco>')\n"
    "r = mujoco.Renderer(m, 8, 8); d = mujoco.MjData(m); mujoco.mj_forward(m, d); r.update_scene(d)\n"
    "print(os.environ.get('MUJOCO_GL'), r.render().shape)\n"
)


def _run(env: dict[str, str]) -> str:
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.strip()


def _bare_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}


def test_headless_process_defaults_to_egl_and_renders() -> None:
    assert _run(_bare_env()) == "egl (8, 8, 3)"


def test_users_backend_wins_over_a_display() -> None:
    assert _run(_bare_env() | {"MUJOCO_GL": "egl", "DISPLAY": ":99"}) == "egl (8, 8, 3)"


def test_desktop_session_keeps_mujocos_default() -> None:
    out = subprocess.run(
        [sys.executable, "-c", "import os, upp; print(os.environ.get('MUJOCO_GL'))"],
        env=_bare_env() | {"DISPLAY": ":99"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.stdout.strip() == "None", out.stderr[-2000:]
