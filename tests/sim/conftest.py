"""Shared fixtures of the simulated-station tests: a station and a flat-board scene."""

from __future__ import annotations

import numpy as np
import pytest

from pinsa.config import StationConfig
from pinsa.sim.station import SimStation, build_sim_station


@pytest.fixture
def station() -> SimStation:
    """A fresh default station (seed 0), not connected."""
    return build_sim_station(StationConfig(), np.random.default_rng(0))
