"""The camera-free model station: the dough model pressed directly, its true field looked at.

``[camera] backend = "model"`` with ``[robot] backend = "model"``. The same ``Station`` as the
simulated and the real ones, so the loop (``pinsa.loop.Flattening``) runs on it unchanged; what it
leaves out is the camera's image and the arm's motion:

::

    new_dough(cfg.world, ...) --> Dough (the world's dough, drawn as the simulated station's)
                                    |                                  ^
    FieldCamera.capture() <---------+ h_m: cells above               | dough.press(point)
        FieldFrame(cloud = the field's cells [+ height noise])       |
    ModelRobot.press(point): the envelope's checks, then ------------+
    SimClock: press_s a press, scan_s a scan (charged as the scan's processing), Home 0 s

Assumptions, stated: the hand presses exactly where it is told (no IK or tracking error), a
press the model's grid cannot hold fails as the simulated arm's does (``sim: ...``), and a scan
sees every cell of the true field above ``[perception] above_plane_m`` (no occlusion, no ROI
crop, no RANSAC), with Gaussian height noise of ``[camera] height_noise_m`` (0: exact). Times
are the ``paper`` profile's least-squares fit to the paper's Table 1 (``table1_fit``: 3.51 s a
press, 4.39 s a scan); the ``measured`` profile has no per-press time, so it is refused.

``sim/`` never imports ``perception/``: the frame carries the cloud, and
``pinsa.perception.field.FieldPerception`` measures it.

Example:
    >>> import numpy as np
    >>> from pinsa.config import StationConfig, model_station
    >>> station = build_model_station(model_station(StationConfig()), np.random.default_rng(0))
    >>> with station:
    ...     frame = station.camera.capture()
    >>> frame.cloud.points_m.shape[1], round(station.clock.now_s(), 2)
    (3, 0.0)
"""

from __future__ import annotations

import functools

import numpy as np

from pinsa.config import StationConfig
from pinsa.dough import Dough
from pinsa.dough.promise import PromiseAudit, audited_press
from pinsa.dough.world import new_dough
from pinsa.errors import ConfigError, InputError
from pinsa.sim.robot import table1_fit, timing_profile
from pinsa.station.base import Camera, Robot, SimClock, Station
from pinsa.station.safety import SafetyEnvelope, safety_envelope
from pinsa.types import DoughCloud, FieldFrame, MotionResult, Plane, PressPoint, PressResult

#: The one timing profile with fixed per-press and per-scan times.
MODEL_TIMING = "paper"


def field_cloud(dough: Dough, min_z_m: float) -> DoughCloud:
    """The true height field as a cloud: one point per cell centre higher than ``min_z_m``."""
    h_m = np.asarray(dough.h_m, dtype=np.float64).ravel()
    flat = np.flatnonzero(h_m > min_z_m)  # row-major: the order np.nonzero gives
    i, j = np.divmod(flat, dough.h_m.shape[1])
    pts = np.empty((flat.size, 3))
    pts[:, 0] = dough.x_m[j]
    pts[:, 1] = dough.y_m[i]
    pts[:, 2] = h_m[flat]
    return DoughCloud(points_m=pts, plane=Plane((0.0, 0.0, 1.0), 0.0), n_roi_points=flat.size)


class FieldCamera(Camera):
    """A camera that yields the dough's true field (``FieldFrame``) and takes no time.

    Args:
        dough: the dough it looks at.
        min_z_m: cells at or below this are board (``[perception] above_plane_m``).
        height_noise_m: standard deviation of the noise added to each cell's height (0: exact).
        clock: the station clock (each frame is stamped with it).
        rng: draws the noise.
    """

    def __init__(
        self,
        dough: Dough,
        min_z_m: float,
        height_noise_m: float,
        clock: SimClock,
        rng: np.random.Generator,
    ) -> None:
        super().__init__()
        self.dough, self.min_z_m, self.height_noise_m = dough, min_z_m, height_noise_m
        self.clock, self.rng = clock, rng

    def describe(self) -> dict[str, str]:
        """What the camera is (``pinsa station --check``)."""
        return {"camera": "model (the dough model's true field)"}

    def _connect(self) -> None:
        """Nothing to open."""

    def _close(self) -> None:
        """Nothing to release."""

    def _capture(self, timeout_s: float) -> FieldFrame:
        cloud = field_cloud(self.dough, self.min_z_m)
        if self.height_noise_m > 0.0:
            cloud.points_m[:, 2] += self.rng.normal(0.0, self.height_noise_m, len(cloud.points_m))
        return FieldFrame.of(cloud, self.clock.now_s())


class ModelRobot(Robot):
    """Presses the dough model where it is told, through the envelope, in ``press_s`` each.

    Args:
        dough: the dough it presses.
        envelope: the station's safety envelope (checked by ``Robot.press`` first).
        clock: advanced ``press_s`` per press; Home takes no time.
        press_s: the time a press takes.
    """

    def __init__(
        self, dough: Dough, envelope: SafetyEnvelope, clock: SimClock, press_s: float
    ) -> None:
        super().__init__(envelope)
        self.dough, self.clock, self.press_s = dough, clock, press_s
        self._at_home = True
        #: what the planner's model promised for each press (``pinsa.dough.promise``); None: off
        self.audit: PromiseAudit | None = None

    def describe(self) -> dict[str, str]:
        """What the robot is (``pinsa station --check``)."""
        return {"robot": "model (presses the dough model)"}

    def _connect(self) -> None:
        """Nothing to open."""

    def _close(self) -> None:
        """Nothing to release."""

    @property
    def at_home(self) -> bool:
        """Whether the hand is back from its last press."""
        return self._at_home

    def _press(
        self,
        point: PressPoint,
        approach_world: np.ndarray,
        bottom_world: np.ndarray,
        yaw_world_rad: float,
    ) -> PressResult:
        self._at_home = False
        self.clock.advance(self.press_s)
        try:
            audited_press(self.dough, point.xy_m, point.yaw_rad, self.audit)
        except InputError as exc:  # the model's grid cannot hold it: as the simulated arm says
            return PressResult(
                point=point, ok=False, duration_s=self.press_s, message=f"sim: {exc}"
            )
        return PressResult(point=point, ok=True, duration_s=self.press_s)

    def _home(self) -> MotionResult:
        self._at_home = True
        return MotionResult(ok=True, duration_s=0.0)


class ModelStation(Station):
    """The model station: ``truth`` is the dough both the camera and the robot work on."""

    camera: FieldCamera
    robot: ModelRobot
    clock: SimClock
    truth: Dough


@functools.cache
def model_times_s() -> tuple[float, float]:
    """The time of a press and of a scan on the model station (``table1_fit``, fitted once)."""
    return table1_fit()


def build_model_station(
    cfg: StationConfig,
    rng: np.random.Generator,
    timing: str = MODEL_TIMING,
    *,
    press_s: float | None = None,
    scan_s: float | None = None,
) -> ModelStation:
    """Build the model station for one episode.

    The generator is used as the simulated station uses it (``build_sim_station``): the
    camera's generator spawned first (it draws the height noise), one for faults (none are
    injected here) and the world's, then the dough drawn from ``rng``; so seed s gives the dough
    ``pinsa run --seed s`` presses on the simulated station (without ``[faults]``).

    Args:
        cfg: the station file (its camera and robot backends are not read: this is the model
            station whatever they say).
        rng: the episode's generator.
        timing: the timing profile (``paper`` only).
        press_s: another time per press (None: ``model_times_s``).
        scan_s: another time per scan (None: ``model_times_s``).

    Raises:
        ConfigError: a timing profile other than ``paper`` (the only one with fixed times).
    """
    timing_profile(cfg.robot, timing)  # an unknown name fails with the known ones
    if timing != MODEL_TIMING:
        raise ConfigError(
            f"timing profile {timing!r}: the model station charges fixed times per press and "
            f"scan, which only the {MODEL_TIMING!r} profile has"
        )
    paper_press_s, paper_scan_s = model_times_s()
    press_s = paper_press_s if press_s is None else press_s
    scan_s = paper_scan_s if scan_s is None else scan_s
    camera_rng = rng.spawn(1)[0]
    rng.spawn(1)  # the faults' generator on the simulated station: kept for the same world draw
    world_rng = rng.spawn(1)[0]
    dough = new_dough(cfg.world, cfg.dough, rng, cfg.hand, world_rng)
    clock = SimClock(processing_s=scan_s)
    camera = FieldCamera(
        dough, cfg.perception.above_plane_m, cfg.camera.height_noise_m, clock, camera_rng
    )
    robot = ModelRobot(dough, safety_envelope(cfg), clock, press_s)
    return ModelStation(camera, robot, clock, truth=dough)


__all__ = [
    "FieldCamera",
    "ModelRobot",
    "ModelStation",
    "build_model_station",
    "field_cloud",
    "model_times_s",
]
