"""Open the station a station file names: ``open_station(config, rng)``, whatever its backends.

``run``, ``bench`` and ``collect`` get their station here and nowhere else, so each works on every
station the factory knows. Backends are registered by name and imported only when chosen (the
simulator's MuJoCo, or a hardware SDK, loads only for the station that uses it). Today the camera
and the robot backends are both ``sim``: the simulated station, whose camera and arm share one
MuJoCo scene.

Example:
    >>> import numpy as np
    >>> from pinsa.config import StationConfig
    >>> station = open_station(StationConfig(), np.random.default_rng(0))
    >>> type(station).__name__, station.truth is not None
    ('SimStation', True)
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import numpy as np

from pinsa.config import StationConfig
from pinsa.errors import ConfigError
from pinsa.station.base import Station

Builder = Callable[[StationConfig, np.random.Generator, str], Station]

#: (camera backend, robot backend) -> "module:function" building the station.
_STATIONS: dict[tuple[str, str], str] = {
    ("sim", "sim"): "pinsa.sim.station:build_sim_station",
}


def known_stations() -> list[tuple[str, str]]:
    """The (camera, robot) backend pairs ``open_station`` can build."""
    return list(_STATIONS)


def open_station(config: StationConfig, rng: np.random.Generator, timing: str = "paper") -> Station:
    """Build the station ``config`` names, not yet connected (use it as a context manager).

    Args:
        config: the station file.
        rng: the episode's generator (a simulated station draws its dough and noise from it).
        timing: the timing profile (``paper`` or ``measured``; see ``pinsa.sim.robot``).

    Raises:
        ConfigError: no station has this pair of camera and robot backends (the message lists
            the pairs there are), or an unknown timing profile.
    """
    pair = (config.camera.backend, config.robot.backend)
    target = _STATIONS.get(pair)
    if target is None:
        known = ", ".join(f"camera {c!r} with robot {r!r}" for c, r in _STATIONS)
        raise ConfigError(
            f"[camera] backend {pair[0]!r} with [robot] backend {pair[1]!r}: no such station; "
            f"known: {known}"
        )
    module_name, function_name = target.split(":")
    build: Builder = getattr(importlib.import_module(module_name), function_name)
    return build(config, rng, timing)
