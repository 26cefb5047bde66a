"""The simulated station: one MuJoCo scene shared by the depth camera, the arm and the dough.

``build_sim_station`` is the embedded default station (DESIGN.md 4): it draws a random dough,
writes the scene, and wires ``SimCamera``, ``SimRobot`` and a ``SimClock`` into the same
``pinsa.station.base.Station`` the hardware uses, so the loop cannot tell them apart.

::

    new_dough(cfg.world, ...) --h_m--> SimScene (MuJoCo: arm, hand, board, markers, hfield)
                                             |                 ^
                      SimCamera.capture() <--+  render         |  pose + hfield rewrite
                                                               |
    SimRobot.press(point): IK + ruckig, checks --> dough.press(true TCP xy, yaw)
    both advance the SimClock (1/fps per frame; trajectory time + command overhead)

Example:
    >>> import numpy as np
    >>> from pinsa.config import StationConfig
    >>> station = build_sim_station(StationConfig(), np.random.default_rng(0))
    >>> station.robot.at_home, round(station.clock.now_s(), 3)
    (True, 0.0)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pinsa.config import FaultConfig, StationConfig
from pinsa.dough import Dough, DoughParams, hand_profile
from pinsa.dough.world import new_dough
from pinsa.sim.camera import SimCamera
from pinsa.sim.fastcam import FastSimCamera
from pinsa.sim.faults import FaultInjector, widen_for_faults
from pinsa.sim.robot import SimRobot, timing_profile
from pinsa.sim.scene import SimScene
from pinsa.station.base import SimClock, Station
from pinsa.station.safety import safety_envelope

F64 = NDArray[np.float64]


class SimStation(Station):
    """A ``Station`` whose ``truth`` is the dough model, plus the simulator's true poses.

    The true transforms are for reports and the calibration-accuracy benchmark only; the loop
    decides from what the camera sees (it calibrates from the marker image).

    Attributes:
        scene: the MuJoCo scene (model, data, poses).
        truth: the ``Dough`` being flattened.
        timing: the timing profile's name.
        faults: the fault injector (None when left out); its ``events`` are the faults that
            were injected, for the episode log.
    """

    camera: SimCamera
    robot: SimRobot
    clock: SimClock
    truth: Dough

    def __init__(
        self,
        camera: SimCamera,
        robot: SimRobot,
        clock: SimClock,
        dough: Dough,
        scene: SimScene,
        timing: str,
        faults: FaultInjector | None = None,
    ) -> None:
        super().__init__(camera, robot, clock, truth=dough)
        self.scene = scene
        self.timing = timing
        self.faults = faults

    @property
    def truth_T_world_board(self) -> F64:
        """The board's true pose in the world (robot base) frame."""
        return self.scene.T_world_board.copy()

    @property
    def truth_T_world_camera(self) -> F64:
        """The camera's true OpenCV pose in the world frame."""
        return self.scene.T_world_camera.copy()

    @property
    def truth_T_board_camera(self) -> F64:
        """The camera's true OpenCV pose in the board frame."""
        return self.scene.T_board_camera()


def build_sim_station(
    cfg: StationConfig,
    rng: np.random.Generator,
    timing: str = "paper",
    inject_faults: bool = True,
) -> SimStation:
    """Build the simulated station for one episode.

    Args:
        cfg: the station file.
        rng: the episode's generator; it draws the dough and seeds the camera noise (same seed,
            same station, bit for bit).
        timing: ``paper`` (calibrated to the paper's Table 1, fixed scan latency) or
            ``measured`` (the cobot's limits, processing charged as measured).
        inject_faults: install the fault layer with ``cfg.faults`` (all rates 0 by default,
            which changes nothing); False leaves it out (to test exactly that).

    Returns:
        The station, not yet connected (use it as a context manager), arm at Home, clock at 0.

    Raises:
        ConfigError: unknown timing profile (the message lists the known ones).
        InputError: ``[faults] dough_pushed`` needs a wider dough grid than the board holds.
    """
    profile = timing_profile(cfg.robot, timing)  # fails first, before any work
    faults: FaultConfig = cfg.faults
    dough_params: DoughParams = widen_for_faults(
        cfg.dough, faults, cfg.perception.roi_m, cfg.board.size_m[1] / 2
    )
    if dough_params is not cfg.dough:
        cfg = cfg.replace(dough=dough_params)
    # spawning does not advance rng: the dough below is drawn as if they were not there
    camera_rng = rng.spawn(1)[0]
    # spawned after the camera's, so the camera's noise is the same with or without faults
    fault_rng = rng.spawn(1)[0]
    # and the world's after both: the same ball, camera noise and faults in every world
    world_rng = rng.spawn(1)[0]
    dough = new_dough(cfg.world, cfg.dough, rng, cfg.hand, world_rng)
    scene = SimScene(cfg, hand_profile(cfg.hand), dough, cfg.robot.joint_limits_deg)
    clock = SimClock(processing_s=profile.scan_latency_s)
    injector = FaultInjector(faults, fault_rng, clock) if inject_faults else None
    camera_cls = FastSimCamera if cfg.camera.renderer == "fast" else SimCamera
    camera = camera_cls(scene, cfg.camera, cfg.noise, clock, camera_rng, injector)
    robot = SimRobot(scene, cfg.robot, profile, safety_envelope(cfg), clock, dough, injector)
    return SimStation(camera, robot, clock, dough, scene, timing, injector)


def build_sim_dry_run(
    cfg: StationConfig, rng: np.random.Generator, timing: str = "paper"
) -> Station:
    """The simulated camera with ``[robot] backend = "none"``: a dry run on a simulated dough.

    The arm stays at Home in the scene; every planned press is checked and kept, none is made.
    """
    from pinsa.backends.dryrun import DryRunRobot

    sim = build_sim_station(cfg, rng, timing)
    return Station(sim.camera, DryRunRobot(safety_envelope(cfg)), sim.clock, truth=sim.truth)


__all__ = ["SimStation", "build_sim_dry_run", "build_sim_station", "safety_envelope"]
