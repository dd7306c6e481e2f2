"""Task families and factors, splits, task manifests, environments.

Importing this package chooses MuJoCo's OpenGL backend where the caller has not (`choose_gl_backend`), before
anything below imports MuJoCo or dm_control, which read ``MUJOCO_GL`` once, at import.
"""

from __future__ import annotations

import ctypes.util
import os


def choose_gl_backend(environ: dict[str, str] | os._Environ[str] = os.environ) -> str | None:
    """Set ``MUJOCO_GL`` where it is unset and no display is: ``egl`` where libEGL loads (frames render headless,
    before and after a dm_control environment is built), else ``disable`` (dm_control would otherwise try GLFW
    and print a warning). A display keeps MuJoCo's own choice. Returns what was set, or None."""
    if "MUJOCO_GL" in environ or environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"):
        return None
    environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "disable"
    return environ["MUJOCO_GL"]


choose_gl_backend()
