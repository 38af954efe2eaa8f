"""upp: visual-prompt-guided unified pushing policy."""

import os as _os

# MuJoCo picks its GL backend from MUJOCO_GL when it is first imported, and without it tries GLFW,
# which fails on a machine with no display ("an OpenGL platform library has not been loaded") the
# first time anything renders. Every upp entry point renders (cameras, videos, the height map), so
# a headless process defaults to EGL (Mesa's llvmpipe on CPU); a user's MUJOCO_GL always wins, and
# a desktop session (DISPLAY / WAYLAND_DISPLAY set) keeps MuJoCo's own default.
if not any(_os.environ.get(k) for k in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")):
    _os.environ["MUJOCO_GL"] = "egl"
