"""Known third-party warnings, silenced in one place; every other one still reaches the user.

MuJoCo 4 warns, at every compile of a model that uses the compiler attribute ``settotalmass``, that the attribute
is deprecated: gymnasium's ``half_cheetah.xml`` and dm_control's ``cheetah.xml`` both use it, and the pipeline
builds thousands of environments, so a smoke run printed the line hundreds of times. The attribute still works (the
compiled cheetah masses are the documented ones; tests/test_dm_control_env.py reads them), so the line says nothing a user
can act on.

MuJoCo reports warnings through one process-wide callback (``mju_user_warning``). Without one it prints to the
terminal; dm_control, when it is imported, installs its own, which logs through absl. `install` sets this module's
callback instead: it drops the messages in `KNOWN_WARNINGS` and passes every other one on to Python's warnings
module as a `MujocoWarning`, which a user can filter or turn into an error like any Python warning. Because
importing dm_control replaces the callback, `benchmark.tasks.envs.make_env` calls `install` right before it builds
an environment (after any import), which is wherever a model is compiled.
"""

from __future__ import annotations

import ctypes
import warnings

import mujoco

KNOWN_WARNINGS = ("compiler attribute 'settotalmass' is deprecated",)
"""Substrings of the MuJoCo warnings that are dropped, each explained in the module docstring."""


class MujocoWarning(UserWarning):
    """A warning MuJoCo raised while compiling or stepping a model (its text unchanged)."""


@ctypes.CFUNCTYPE(None, ctypes.c_char_p)
def _on_mujoco_warning(message: bytes) -> None:
    # Defined at module level so that the C side's pointer stays alive for the whole process.
    text = message.decode(errors="replace")
    if not any(known in text for known in KNOWN_WARNINGS):
        warnings.warn(text, MujocoWarning, stacklevel=2)


def install() -> None:
    """Route MuJoCo's warnings through `KNOWN_WARNINGS` to Python's warnings module (idempotent, cheap)."""
    mujoco.set_mju_user_warning(_on_mujoco_warning)
