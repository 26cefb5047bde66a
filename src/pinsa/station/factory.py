"""Open the station a station file names: ``open_station(config, rng)``, whatever its backends.

``run``, ``bench`` and ``collect`` get their station here and nowhere else, so each works on every
station the factory knows. Backends are registered by name and imported only when chosen (the
simulator's MuJoCo, or a hardware SDK, loads only for the station that uses it).

- ``[camera] backend = "sim"``: the simulated station; its camera and arm share one MuJoCo scene,
  so it pairs with the simulated arm, or with ``none`` (a dry run on the simulated camera).
- ``[camera] backend = "model"`` with ``[robot] backend = "model"``: the camera-free model
  station (``pinsa.sim.model``): the dough model pressed directly, its true field looked at.
- the ``kinect`` camera pairs with the ``doosan`` arm or ``none``: a station on the wall clock, with
  no ground truth. The ``replay`` camera pairs with ``none`` only: a recording is not the dough
  on the board, and nothing but the live camera ever drives an arm that moves (replay is for dry
  runs); ``replay`` with ``doosan`` is refused before anything opens.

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
from typing import Any

import numpy as np

from pinsa.config import StationConfig
from pinsa.errors import ConfigError
from pinsa.station.base import Camera, Clock, Robot, Station, WallClock
from pinsa.station.safety import SafetyEnvelope, safety_envelope

SimBuilder = Callable[[StationConfig, np.random.Generator, str], Station]
CameraBuilder = Callable[[StationConfig, Clock], Camera]
RobotBuilder = Callable[[StationConfig, SafetyEnvelope, Clock], Robot]

#: Simulated stations: (camera "sim", robot backend) -> "module:function".
_SIM_STATIONS: dict[tuple[str, str], str] = {
    ("sim", "sim"): "pinsa.sim.station:build_sim_station",
    ("sim", "none"): "pinsa.sim.station:build_sim_dry_run",
    ("model", "model"): "pinsa.sim.model:build_model_station",
}
#: Hardware cameras and robots, each opened on its own: backend -> "module:function".
_CAMERAS: dict[str, str] = {
    "kinect": "pinsa.station.kinect:open_kinect",
    "replay": "pinsa.station.recording:open_replay",
}
_ROBOTS: dict[str, str] = {
    "doosan": "pinsa.station.doosan:open_doosan",
    "none": "pinsa.station.dryrun:open_dry_run",
}
#: The hardware cameras that see the board as it is now: the only ones a moving arm may follow.
_LIVE_CAMERAS = frozenset({"kinect"})
#: The robots that move (``none`` only draws its plan).
_MOVING_ROBOTS = frozenset({"doosan"})


def known_stations() -> list[tuple[str, str]]:
    """The (camera, robot) backend pairs ``open_station`` can build."""
    hardware = [
        (c, r) for c in _CAMERAS for r in _ROBOTS if c in _LIVE_CAMERAS or r not in _MOVING_ROBOTS
    ]
    return [*_SIM_STATIONS, *hardware]


def simulated(config: StationConfig) -> bool:
    """Whether ``config`` names a simulated station (one with ground truth: ``Station.truth``)."""
    return (config.camera.backend, config.robot.backend) in _SIM_STATIONS


def _load(target: str) -> Any:
    module_name, function_name = target.split(":")
    return getattr(importlib.import_module(module_name), function_name)


def _check_pair(config: StationConfig) -> tuple[str, str]:
    pair = (config.camera.backend, config.robot.backend)
    if pair[0] in _CAMERAS and pair[0] not in _LIVE_CAMERAS and pair[1] in _MOVING_ROBOTS:
        raise ConfigError(
            f"[camera] backend {pair[0]!r} with [robot] backend {pair[1]!r}: a {pair[0]} camera "
            "shows a recording, not the dough the arm would press, so it never drives an arm "
            'that moves; use it for a dry run ([robot] backend = "none") or use the live camera'
        )
    if pair not in known_stations():
        known = ", ".join(f"camera {c!r} with robot {r!r}" for c, r in known_stations())
        why = (
            "the simulated camera sees the simulated arm's scene"
            if "sim" in pair
            else "the model camera sees the model robot's dough"
            if "model" in pair
            else "no such station"
        )
        raise ConfigError(
            f"[camera] backend {pair[0]!r} with [robot] backend {pair[1]!r}: {why}; known: {known}"
        )
    return pair


def open_station(config: StationConfig, rng: np.random.Generator, timing: str = "paper") -> Station:
    """Build the station ``config`` names, not yet connected (use it as a context manager).

    Args:
        config: the station file.
        rng: the episode's generator (a simulated station draws its dough and noise from it).
        timing: the simulated timing profile (``paper`` or ``measured``; see ``pinsa.sim.robot``);
            a hardware station runs on the wall clock and ignores it.

    Raises:
        ConfigError: no station has this pair of camera and robot backends (the message lists
            the pairs there are), or an unknown timing profile.
    """
    pair = _check_pair(config)
    if pair in _SIM_STATIONS:
        build: SimBuilder = _load(_SIM_STATIONS[pair])
        return build(config, rng, timing)
    clock = WallClock()
    camera: Camera = _load(_CAMERAS[pair[0]])(config, clock)
    robot: Robot = _load(_ROBOTS[pair[1]])(config, safety_envelope(config), clock)
    return Station(camera, robot, clock)


def open_camera(config: StationConfig, rng: np.random.Generator) -> Camera:
    """The station's camera alone, not yet connected (``capture``, ``calibrate``, ``record``).

    The simulated camera comes with its scene (a dough drawn from ``rng``, the arm at Home); a
    hardware camera is opened without touching the robot.

    Raises:
        ConfigError: an unknown camera backend.
    """
    backend = config.camera.backend
    if backend in ("sim", "model"):  # a simulated camera comes with its station's dough
        build: SimBuilder = _load(_SIM_STATIONS[(backend, backend)])
        return build(config, rng, "paper").camera
    if backend not in _CAMERAS:
        raise ConfigError(
            f"[camera] backend {backend!r}: unknown; known: sim, {', '.join(_CAMERAS)}"
        )
    camera: Camera = _load(_CAMERAS[backend])(config, WallClock())
    return camera


def open_robot(config: StationConfig) -> Robot | None:
    """The station's robot alone, not yet connected (``pinsa station --check``).

    None for the simulated arm and the model robot, which exist only inside their stations.

    Raises:
        ConfigError: an unknown robot backend.
    """
    backend = config.robot.backend
    if backend in ("sim", "model"):
        return None
    if backend in _MOVING_ROBOTS:
        _check_pair(config)  # not even a check connects an arm a replayed camera would drive
    if backend not in _ROBOTS:
        raise ConfigError(f"[robot] backend {backend!r}: unknown; known: sim, {', '.join(_ROBOTS)}")
    robot: Robot = _load(_ROBOTS[backend])(config, safety_envelope(config), WallClock())
    return robot
