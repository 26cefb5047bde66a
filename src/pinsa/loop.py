"""The look-and-move loop (paper Alg. 1), on any Station, simulated or real.

::

    camera.capture() --> segment_dough() --> measure() --> DoughState
          ^                                                   |
          |                                     H <= H_th ? --+--> outcome "flat"
     robot.home()                                             |
          ^                                        strategy.safe_plan(state)
          |                                                   |
          +---------- robot.press(p) for p in plan <----------+

The loop decides only from what the camera sees (through the marker calibration); the simulator's
ground truth is never read here. Whatever happens, the robot ends at Home and the episode carries
an explicit outcome.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from pinsa.config import StationConfig
from pinsa.errors import HardwareError, PerceptionError, SafetyError
from pinsa.geometry import invert
from pinsa.station.base import Station
from pinsa.strategies.base import Strategy
from pinsa.types import Calibration, DoughState, Frame, PressPoint

OUTCOMES = ("flat", "max_presses", "stalled", "perception_failed", "aborted")


class CameraPerception:
    """The paper's perception: markers for the extrinsics, then segment and measure each frame.

    The loop takes any object with these two methods, so a test or a learned perception can
    stand in without touching the loop.
    """

    def __init__(self, config: StationConfig) -> None:
        self.config = config

    def calibrate(self, frame: Frame) -> Calibration:
        """Camera extrinsics from the two ArUco markers in the frame's image."""
        from pinsa.perception.markers import calibrate

        return calibrate(frame.image, frame.intrinsics, self.config.markers, self.config.board)

    def measure(
        self, frame: Frame, calibration: Calibration, rng: np.random.Generator
    ) -> DoughState:
        """Segment the dough out of the frame's cloud and measure it."""
        from pinsa.perception import measure, segment_dough

        cloud = segment_dough(
            frame.points_m, calibration.T_board_camera, self.config.perception, rng
        )
        return measure(cloud)


@dataclass(frozen=True)
class PressRecord:
    """One press as planned and as executed."""

    xy_m: tuple[float, float]
    yaw_rad: float
    source: str
    note: str
    ok: bool
    duration_s: float
    message: str = ""


@dataclass(frozen=True, eq=False)
class ScanRecord:
    """One look: the state measured and the presses planned from it.

    Attributes:
        index: 0 for the first scan.
        time_s: station clock when the frame was captured.
        height_m: the measured dough height H.
        state: the full measured state (not serialised; for pictures and learning).
        home_s: time the move to Home took before this scan.
        capture_s: capture time (including retries).
        processing_s: perception and planning time charged to the episode.
        presses: the presses made from this scan.
    """

    index: int
    time_s: float
    height_m: float
    state: DoughState
    home_s: float
    capture_s: float
    processing_s: float
    presses: tuple[PressRecord, ...] = ()


@dataclass(frozen=True)
class Event:
    """Something the loop noticed and how it responded (faults, refused targets, retries)."""

    time_s: float
    kind: str
    message: str


@dataclass(frozen=True, eq=False)
class Episode:
    """The result of one flattening run."""

    strategy: str
    outcome: str
    reason: str
    scans: tuple[ScanRecord, ...]
    calibration: Calibration | None
    duration_s: float
    events: tuple[Event, ...] = field(default=())
    calibration_s: float = 0.0

    @property
    def presses(self) -> int:
        """N_a: presses executed (successful or not)."""
        return sum(len(s.presses) for s in self.scans)

    @property
    def n_scans(self) -> int:
        """Scans taken, the first one included."""
        return len(self.scans)

    @property
    def final_height_m(self) -> float:
        """H of the last scan (NaN when no scan succeeded)."""
        return self.scans[-1].height_m if self.scans else float("nan")

    @property
    def initial_height_m(self) -> float:
        """H of the first scan (NaN when no scan succeeded)."""
        return self.scans[0].height_m if self.scans else float("nan")

    @property
    def press_time_s(self) -> float:
        """Robot time spent in press primitives."""
        return sum(p.duration_s for s in self.scans for p in s.presses)

    @property
    def scan_time_s(self) -> float:
        """Time spent calibrating, going Home, capturing and processing."""
        return self.calibration_s + sum(s.home_s + s.capture_s + s.processing_s for s in self.scans)

    @property
    def presses_per_s(self) -> float:
        """N_a / T (paper Table 1's frequency)."""
        return self.presses / self.duration_s if self.duration_s > 0 else 0.0


def run_episode(
    station: Station,
    strategy: Strategy,
    config: StationConfig,
    rng: np.random.Generator,
    on_scan: Callable[[ScanRecord, int], None] | None = None,
    perception: CameraPerception | None = None,
) -> Episode:
    """Flatten the dough on ``station`` with ``strategy`` until an outcome is reached.

    Args:
        station: a connected station (camera, robot, clock).
        strategy: chooses press points from each measured state.
        config: the station file (task thresholds, perception, markers, board).
        rng: the one generator for perception and the strategy.
        on_scan: called after each scan with the record and the presses so far (progress display).
        perception: frame -> calibration and state (default: ``CameraPerception(config)``).

    Returns:
        The episode; its ``outcome`` is one of ``OUTCOMES``. The robot is at Home afterwards.
    """
    run = _Run(station, strategy, config, rng, on_scan, perception or CameraPerception(config))
    try:
        outcome, reason = run.execute()
    finally:
        run.ensure_home()
    return Episode(
        strategy=strategy.name,
        outcome=outcome,
        reason=reason,
        scans=tuple(run.scans),
        calibration=run.calibration,
        duration_s=station.clock.now_s() - run.t0_s,
        events=tuple(run.events),
        calibration_s=run.calibration_s,
    )


class _Run:
    """State of one episode while it runs (kept out of the public API)."""

    def __init__(
        self,
        station: Station,
        strategy: Strategy,
        config: StationConfig,
        rng: np.random.Generator,
        on_scan: Callable[[ScanRecord, int], None] | None,
        perception: CameraPerception,
    ) -> None:
        self.station, self.strategy, self.config, self.rng = station, strategy, config, rng
        self.perception = perception
        self.on_scan = on_scan
        self.scans: list[ScanRecord] = []
        self.events: list[Event] = []
        self.calibration: Calibration | None = None
        self.t0_s = station.clock.now_s()
        self.n_presses = 0
        self.calibration_s = 0.0

    def log(self, kind: str, message: str) -> None:
        self.events.append(Event(self.station.clock.now_s(), kind, message))

    def execute(self) -> tuple[str, str]:
        task = self.config.task
        home_s = self.go_home()
        t_cal = self.station.clock.now_s()
        try:
            self.calibration = self.calibrate()
        except PerceptionError as exc:
            self.calibration_s = self.station.clock.now_s() - t_cal
            self.log("calibration_failed", str(exc))
            return "perception_failed", f"calibration: {exc}"
        self.calibration_s = self.station.clock.now_s() - t_cal
        T_world_board = self.calibration.T_world_camera @ invert(self.calibration.T_board_camera)
        self.station.robot.set_board_frame(T_world_board)
        while True:
            try:
                record, perception_s = self.scan(home_s)
            except PerceptionError as exc:
                self.log("perception_failed", str(exc))
                return "perception_failed", str(exc)
            ended = self.ended(record)
            plan: list[PressPoint] = []
            t_plan = time.perf_counter()
            if ended is None:
                budget = task.max_presses - self.n_presses
                plan = self.strategy.safe_plan(record.state, self.rng)[:budget]
            # one charge per scan: perception and planning are the scan's processing
            charged = self.station.clock.charge_processing(
                perception_s + time.perf_counter() - t_plan
            )
            record = replace(record, processing_s=charged)
            self.scans.append(record)
            if self.on_scan is not None:
                self.on_scan(record, self.n_presses)
            if ended is not None:
                return ended
            if not plan:
                return "aborted", f"strategy {self.strategy.name} planned no press"
            presses, failure = self.press_all(plan)
            self.scans[-1] = replace(record, presses=presses)
            if failure:
                return "aborted", failure
            home_s = self.go_home()

    def ended(self, record: ScanRecord) -> tuple[str, str] | None:
        """The outcome this scan ends the episode with, or None to go on pressing."""
        task = self.config.task
        if record.height_m <= task.height_threshold_m:
            return "flat", (
                f"H = {record.height_m * 1000:.1f} mm <= {task.height_threshold_m * 1000:.1f} mm"
            )
        if self.n_presses >= task.max_presses:
            return "max_presses", f"press budget of {task.max_presses} spent"
        n = task.stall_scans
        if len(self.scans) >= n - 1:  # this scan and the n - 1 before it
            drop = self.scans[-(n - 1)].height_m - record.height_m
            if drop < task.stall_min_drop_m:
                return "stalled", (
                    f"H fell {drop * 1000:.2f} mm over the last {n} scans "
                    f"(< {task.stall_min_drop_m * 1000:.1f} mm)"
                )
        return None

    def go_home(self) -> float:
        result = self.station.robot.home()
        if not result.ok:
            raise HardwareError(f"robot could not reach Home: {result.message}")
        return result.duration_s

    def calibrate(self) -> Calibration:
        cal = self.perception.calibrate(self.capture())
        if len(cal.markers_seen) < 2:
            self.log("calibration_partial", f"calibrated from markers {cal.markers_seen} only")
        return cal

    def capture(self) -> Frame:
        retries = self.config.task.capture_retries
        for attempt in range(retries + 1):
            try:
                return self.station.camera.capture()
            except HardwareError as exc:
                self.log("capture_failed", f"attempt {attempt + 1}/{retries + 1}: {exc}")
        raise PerceptionError(f"no frame from the camera after {retries + 1} attempts")

    def scan(self, home_s: float) -> tuple[ScanRecord, float]:
        """Capture and measure; retry captures whose frame cannot be segmented.

        Returns:
            The record (processing not yet charged) and the perception time it took.
        """
        assert self.calibration is not None
        clock = self.station.clock
        retries = self.config.task.capture_retries
        t_scan = clock.now_s()
        last_error: PerceptionError | None = None
        for attempt in range(retries + 1):
            frame = self.capture()
            capture_s = clock.now_s() - t_scan
            t_proc = time.perf_counter()
            try:
                state = self.perception.measure(frame, self.calibration, self.rng)
            except PerceptionError as exc:
                last_error = exc
                clock.charge_processing(time.perf_counter() - t_proc)
                self.log("segmentation_failed", f"attempt {attempt + 1}/{retries + 1}: {exc}")
                continue
            record = ScanRecord(
                index=len(self.scans),
                time_s=frame.timestamp_s,
                height_m=state.height_m,
                state=state,
                home_s=home_s,
                capture_s=capture_s,
                processing_s=0.0,
            )
            return record, time.perf_counter() - t_proc
        raise PerceptionError(f"scan failed after {retries + 1} attempts: {last_error}")

    def press_all(self, plan: list[PressPoint]) -> tuple[tuple[PressRecord, ...], str]:
        """Press each point; a refused target is skipped and logged, a failed press aborts."""
        records: list[PressRecord] = []
        for point in plan:
            try:
                result = self.station.robot.press(point)
            except SafetyError as exc:
                self.log("target_refused", str(exc))
                continue
            self.n_presses += 1
            records.append(
                PressRecord(
                    point.xy_m,
                    point.yaw_rad,
                    point.source,
                    point.note,
                    result.ok,
                    result.duration_s,
                    result.message,
                )
            )
            if not result.ok:
                self.log("press_failed", result.message)
                return tuple(records), f"press failed: {result.message}"
        if not records:
            return (), "every planned target was refused by the safety envelope"
        return tuple(records), ""

    def ensure_home(self) -> None:
        robot = self.station.robot
        if robot.connected and not robot.at_home:
            result = robot.home()
            if not result.ok:
                self.log("home_failed", result.message)
