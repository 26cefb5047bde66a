"""The simulated station: the MuJoCo scene, a noisy depth camera, the arm and its timing, faults.

The dough it presses is the model of ``pinsa.dough``; ``pinsa.backends.factory`` opens this station
when the station file names the ``sim`` backends.
"""

import os
import sys

from pinsa.errors import ConfigError

#: ``MUJOCO_GL`` values MuJoCo accepts on Linux (its ``gl_context`` module), the three that
#: matter first: EGL (headless GPU), OSMesa (software) and GLFW (a display).
MUJOCO_GL_VALUES = ("egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1", "")
#: Values that turn MuJoCo's rendering off (the simulated camera then fails at connect).
MUJOCO_GL_OFF = ("disable", "disabled", "off", "false", "0")


def check_mujoco_gl(value: str | None) -> None:
    """Refuse a ``MUJOCO_GL`` that MuJoCo would refuse at import with a traceback.

    Raises:
        ConfigError: one line naming ``MUJOCO_GL`` and the values allowed.
    """
    if value is None or not sys.platform.startswith("linux"):
        return  # elsewhere MuJoCo's own list differs (wgl, cgl); leave it to MuJoCo
    v = value.lower().strip()
    if v not in MUJOCO_GL_VALUES + MUJOCO_GL_OFF:
        raise ConfigError(
            f"MUJOCO_GL={value!r} is not a MuJoCo rendering backend; set MUJOCO_GL to egl "
            "(headless GPU, the default), osmesa (software) or glfw (a display), or leave it unset"
        )


# Headless Linux renders through EGL. Applied only when the user chose no backend and before
# MuJoCo reads the variable at import (every sim module is imported after this package); a
# backend MuJoCo does not know is refused here in one line (MuJoCo raises at import), one that
# fails to start raises HardwareError at connect.
if "mujoco" not in sys.modules:
    check_mujoco_gl(os.environ.get("MUJOCO_GL"))
    if sys.platform.startswith("linux"):
        os.environ.setdefault("MUJOCO_GL", "egl")
