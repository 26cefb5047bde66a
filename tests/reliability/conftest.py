"""Fixtures of the reliability tests: whether the simulated camera can render here."""

from __future__ import annotations

import numpy as np
import pytest

from pinsa.config import StationConfig
from pinsa.errors import HardwareError
from pinsa.sim.station import build_sim_station


@pytest.fixture(scope="session")
def gl_ok() -> bool:
    """Whether MuJoCo can open a headless GL context here (rendering tests skip otherwise)."""
    station = build_sim_station(StationConfig(), np.random.default_rng(0))
    try:
        station.camera.connect()
    except HardwareError:
        return False
    station.camera.close()
    return True


@pytest.fixture
def need_gl(gl_ok: bool) -> None:
    """Skip a test that renders when no GL context is available."""
    if not gl_ok:
        pytest.skip("no headless OpenGL context (set MUJOCO_GL=egl)")
