"""Keyboard teleop, scripted sessions and the A/B runner.

Offscreen rendering needs a GL backend: with no display, default to EGL (MuJoCo
reads MUJOCO_GL when it is first imported, so this must run before it).
"""

import os as _os
import sys as _sys

if (
    _sys.platform.startswith("linux")
    and not _os.environ.get("DISPLAY")
    and "mujoco" not in _sys.modules
):
    _os.environ.setdefault("MUJOCO_GL", "egl")
