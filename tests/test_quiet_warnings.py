"""Known third-party warnings are silenced in one place (`benchmark.tasks.quiet_warnings`); others still reach
the user."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest
from repo_paths import REPO

from benchmark.tasks.envs import make_env
from benchmark.tasks.families import FAMILIES, get_family
from benchmark.tasks.manifest import make_task
from benchmark.tasks.quiet_warnings import MujocoWarning

# Both backends in one fresh process, a gymnasium family before and after dm_control is imported (which installs
# its own warning route), as the pipeline's workers build them; every output line is kept.
BUILD_EVERY_FAMILY = """
import warnings
warnings.simplefilter("always")
from benchmark.tasks.envs import make_env
from benchmark.tasks.families import FAMILIES, get_family
from benchmark.tasks.manifest import make_task
for name in [*FAMILIES, *FAMILIES]:
    env = make_env(make_task(name, "train", 0, get_family(name).defaults()))
    env.reset(seed=0)
    env.step(env.action_space.sample())
print("built")
"""


def test_building_each_familys_environment_prints_no_warning():
    result = subprocess.run([sys.executable, "-c", BUILD_EVERY_FAMILY], capture_output=True, text=True, cwd=REPO,
                            check=True)
    assert result.stdout == "built\n"
    assert result.stderr == "", result.stderr[:500]


@pytest.mark.parametrize("family", ["halfcheetah-vel", "dmc-cheetah-vel"])
def test_any_other_mujoco_warning_still_reaches_the_user(family):
    """An unstable state is a real MuJoCo warning: it arrives as a `MujocoWarning` with MuJoCo's text."""
    assert family in FAMILIES
    env = make_env(make_task(family, "train", 0, get_family(family).defaults()))
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    data.qpos[:] = np.nan
    with pytest.warns(MujocoWarning, match="Nan, Inf or huge value"):
        mujoco.mj_step(model, data)
