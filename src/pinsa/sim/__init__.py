"""The simulated station: the MuJoCo scene, a noisy depth camera, the arm and its timing, faults.

The dough it presses is the model of ``pinsa.dough``; ``pinsa.station.factory`` opens this station
when the station file names the ``sim`` backends.
"""

import os
import sys

# Headless Linux renders through EGL. Applied only when the user chose no backend and before
# MuJoCo reads the variable at import (every sim module is imported after this package); a
# backend that fails raises HardwareError at connect.
if sys.platform.startswith("linux") and "mujoco" not in sys.modules:
    os.environ.setdefault("MUJOCO_GL", "egl")
