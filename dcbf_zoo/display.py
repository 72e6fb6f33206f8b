"""Which OpenGL MuJoCo renders with: a window's where there is a display, EGL where there is none.

MuJoCo reads `$MUJOCO_GL` once, when `mujoco` is first imported, and defaults to GLFW, which
needs a display. `import dcbf_zoo` calls `choose_gl_backend()` first, so that on a headless Linux
machine (no `$DISPLAY`, no `$WAYLAND_DISPLAY`) offscreen rendering works through EGL without the
user knowing the variable. A value the user set is never changed.
"""

from __future__ import annotations

import os
import sys


def headless() -> bool:
    """No display to open a window on (Linux without X or Wayland)."""
    return sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_gl_backend() -> str | None:
    """Set `MUJOCO_GL=egl` on a headless machine unless it is set; returns the value in force."""
    if headless() and not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL")
