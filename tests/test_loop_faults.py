"""The loop's response to each fault, on a scripted station: remove a response and a test fails."""

from __future__ import annotations

import dataclasses
import json
from typing import ClassVar

import numpy as np
import pytest

from fakes import FakeCamera, FakeRobot, ScriptedPerception
from pinsa.config import StationConfig, TaskConfig
from pinsa.errors import PerceptionError
from pinsa.loop import CalibrationFile, Event, run_episode
from pinsa.station.base import SimClock, Station
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.types import Calibration, MotionResult, Plane, PressResult

CTX = StrategyContext(workspace_m=(-0.19, 0.19, -0.19, 0.19))


class Log:
    """One timeline of what the camera and the robot did."""

    def __init__(self) -> None:
        self.items: list[str] = []


class LoggingCamera(FakeCamera):
    def __init__(self, clock, log):
        super().__init__(clock)
        self.log = log

    def _capture(self, timeout_s):
        self.log.items.append("capture")
        return super()._capture(timeout_s)


class FlakyRobot(FakeRobot):
    """Fails the presses whose call numbers (0-based) are in ``fail_calls``."""

    def __init__(self, clock, log, fail_calls=(), home_ok=True):
        super().__init__(clock)
        self.log = log
        self.fail_calls = set(fail_calls)
        self.calls = 0
        self.home_ok = home_ok

    def _press(self, point, approach_world, bottom_world, yaw_world_rad):
        k = self.calls
        self.calls += 1
        self._at_home = False
        self.clock.advance(1.0)
        if k in self.fail_calls:
            self.log.items.append("press_failed")
            return PressResult(point, ok=False, duration_s=1.0, message="protective stop")
        self.log.items.append("press")
        self.pressed.append(point)
        return PressResult(point, ok=True, duration_s=1.0)

    def _home(self):
        self.log.items.append("home")
        if not self.home_ok:
            return MotionResult(ok=False, duration_s=0.0, message="protective stop not reset")
        return super()._home()


def run(
    strategy="greedy",
    task=None,
    fail_calls=(),
    perception=None,
    home_ok=True,
    station_extra=None,
    **perc_kw,
):
    clock = SimClock(processing_s=0.5)
    log = Log()
    cam = LoggingCamera(clock, log)
    robot = FlakyRobot(clock, log, fail_calls, home_ok)
    station = Station(cam, robot, clock)
    if station_extra is not None:
        station_extra(station)
    perception = perception(robot) if perception else ScriptedPerception(robot, **perc_kw)
    cfg = StationConfig(task=task or TaskConfig())
    with station:
        ep = run_episode(
            station,
            make_strategy(strategy, CTX),
            cfg,
            np.random.default_rng(0),
            perception=perception,
        )
    return ep, robot, log


def kinds(ep):
    return [e.kind for e in ep.events]


# ---- failed presses --------------------------------------------------------------------------


def test_after_a_failed_press_the_arm_goes_home_and_the_dough_is_scanned_afresh():
    task = TaskConfig(max_press_failures=2)
    ep, robot, log = run("human-like", task=task, fail_calls=(1,), h0_m=0.05, drop_m=0.004)
    assert ep.outcome == "flat" and robot.at_home
    i = log.items.index("press_failed")
    # the stopped arm goes Home, then a new look: no press from the plan made before the failure
    assert log.items[i + 1 : i + 3] == ["home", "capture"]
    k = kinds(ep)
    assert k.index("press_failed") < k.index("plan_discarded") < k.index("press_retry")
    failed_scan = next(s for s in ep.scans if any(not p.ok for p in s.presses))
    assert failed_scan.presses[-1].ok is False  # nothing after the failure in that scan


def test_the_bounded_number_of_failures_ends_aborted():
    task = TaskConfig(max_press_failures=3)
    ep, robot, log = run(task=task, fail_calls=range(1, 100), h0_m=0.05, drop_m=0.002)
    assert ep.outcome == "aborted" and "3 of 3" in ep.reason and "protective stop" in ep.reason
    assert log.items.count("press_failed") == 3 and robot.at_home
    # every failure: Home before anything else, and a capture before the next press
    for i, item in enumerate(log.items):
        if item == "press_failed" and i + 1 < len(log.items):
            assert log.items[i + 1] == "home"
    assert kinds(ep).count("press_retry") == 2


def test_by_default_the_first_failure_aborts():
    ep, robot, _ = run(fail_calls=(0,))
    assert ep.outcome == "aborted" and "1 of 1" in ep.reason and robot.at_home


def test_a_robot_that_cannot_go_home_ends_aborted_not_in_a_traceback():
    ep, _, _ = run(home_ok=False)
    assert ep.outcome == "aborted" and "could not reach Home" in ep.reason
    assert "hardware_failed" in kinds(ep)


# ---- states no press may come from -----------------------------------------------------------


class EdgePerception(ScriptedPerception):
    """A dough whose footprint reaches the ROI's +y side (pushed partly out of the crop)."""

    def measure(self, frame, calibration, rng):
        state = super().measure(frame, calibration, rng)
        pts = state.cloud.points_m.copy()
        pts[:, 1] += 0.2 - pts[:, 1].max() + 0.015  # up to y = 0.215, 5 mm from the ROI side
        return dataclasses.replace(state, cloud=dataclasses.replace(state.cloud, points_m=pts))


def test_a_dough_reaching_past_the_roi_ends_aborted_without_a_press():
    ep, robot, _ = run(perception=EdgePerception)
    assert ep.outcome == "aborted" and "ROI" in ep.reason and "y = +0.220" in ep.reason
    assert not robot.pressed and "dough_outside_roi" in kinds(ep)


class TiltedPlane(ScriptedPerception):
    """The board plane in the depth is tilted 5 deg: the calibration does not fit the scene."""

    def measure(self, frame, calibration, rng):
        state = super().measure(frame, calibration, rng)
        a = np.radians(5.0)
        cloud = dataclasses.replace(state.cloud, plane=Plane((np.sin(a), 0.0, np.cos(a)), 0.0))
        return dataclasses.replace(state, cloud=cloud)


def test_a_board_plane_off_the_calibration_is_never_pressed_from():
    ep, robot, _ = run(perception=TiltedPlane, task=TaskConfig(capture_retries=1))
    assert ep.outcome == "perception_failed" and "does not fit" in ep.reason
    assert kinds(ep).count("calibration_mismatch") == 2 and not robot.pressed


class NaNState(ScriptedPerception):
    def measure(self, frame, calibration, rng):
        return dataclasses.replace(super().measure(frame, calibration, rng), height_m=np.nan)


def test_a_non_finite_state_is_rejected():
    ep, robot, _ = run(perception=NaNState)
    assert ep.outcome == "perception_failed" and "not finite" in ep.reason and not robot.pressed


# ---- calibration -----------------------------------------------------------------------------


def _good(ids=(0, 1)):
    T = np.eye(4)
    T[:3, 3] = (0.45, 0.0, 0.0)
    return Calibration(np.eye(4), T, 0.1, ids)


class ScriptedCalibration(ScriptedPerception):
    """Calibrations from a script: an item is a Calibration, or None for 'no marker found'."""

    script: ClassVar[list] = []

    def __init__(self, robot, **kw):
        super().__init__(robot, **kw)
        self.left = list(self.script)

    def calibrate(self, frame):
        item = self.left.pop(0) if self.left else None
        if item is None:
            raise PerceptionError("no ArUco marker found")
        return item


def perception_with(*script):
    return type("P", (ScriptedCalibration,), {"script": list(script)})


def test_markers_not_seen_at_first_are_looked_for_again():
    ep, _, _ = run(perception=perception_with(None, None, _good()))
    assert ep.outcome == "flat" and ep.calibration_source == "markers"
    assert kinds(ep).count("calibration_failed") == 2


def test_one_marker_is_used_only_when_both_are_never_seen():
    ep, _, _ = run(perception=perception_with(_good((1,)), _good((0, 1))))
    assert ep.calibration.markers_seen == (0, 1) and ep.calibration_source == "markers"
    ep, _, _ = run(perception=perception_with(_good((1,)), None, None))
    assert ep.outcome == "flat" and ep.calibration_source == "one marker"


def test_without_markers_or_a_kept_calibration_the_loop_refuses_to_start():
    ep, robot, log = run(perception=perception_with())
    assert ep.outcome == "perception_failed" and "no last good calibration" in ep.reason
    assert not robot.pressed and "press" not in log.items and robot.at_home


def test_the_last_good_calibration_is_kept_and_used_when_markers_are_hidden(tmp_path):
    path = tmp_path / "calibration.json"
    task = TaskConfig(calibration_file=str(path))
    run(task=task)  # a good calibration is kept
    kept = json.loads(path.read_text())
    assert kept["kind"] == "pinsa calibration" and kept["markers_seen"] == [0, 1]
    ep, robot, _ = run(task=task, perception=perception_with())
    assert ep.outcome == "flat" and robot.pressed
    assert ep.calibration_source == "file" and "calibration_fallback" in kinds(ep)
    np.testing.assert_allclose(ep.calibration.T_world_camera, _good().T_world_camera)


def test_a_one_marker_calibration_is_not_kept(tmp_path):
    path = tmp_path / "calibration.json"
    run(task=TaskConfig(calibration_file=str(path)), perception=perception_with(*[_good((1,))] * 3))
    assert not path.exists()


@pytest.mark.parametrize(
    ("change", "why"),
    [
        (lambda d: d.update(layout={**d["layout"], "board": [[0.5, 0.0, 0.0], 0.0]}), "layout"),
        (lambda d: d.update(T_board_camera=[[2.0, 0, 0, 0]] * 4), "malformed"),
        (lambda d: d.update(format_version=99), "format_version"),
        (lambda d: d.pop("T_world_camera"), "malformed"),
        (lambda d: d.update(kind="something else"), "not a pinsa calibration"),
    ],
)
def test_a_kept_calibration_for_another_station_or_corrupt_is_refused(tmp_path, change, why):
    path = tmp_path / "calibration.json"
    task = TaskConfig(calibration_file=str(path))
    run(task=task)
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    ep, robot, _ = run(task=task, perception=perception_with())
    assert ep.outcome == "perception_failed" and why in ep.reason and not robot.pressed


def test_an_unreadable_kept_calibration_is_refused(tmp_path):
    path = tmp_path / "calibration.json"
    path.write_text("{ not json")
    store = CalibrationFile(path, StationConfig())
    cal, why = store.load()
    assert cal is None and "unreadable" in why


# ---- the episode log -------------------------------------------------------------------------


class _Injected:
    def __init__(self, events):
        self.events = events


def test_injected_faults_are_merged_into_the_log_before_the_response():
    from pinsa.sim.faults import InjectedFault

    def add(station):
        station.faults = _Injected([InjectedFault(0.0, "camera_timeout", "no frame")])

    ep, _, _ = run(station_extra=add)
    assert ep.events[0] == Event(0.0, "fault:camera_timeout", "no frame")
    times = [e.time_s for e in ep.events]
    assert times == sorted(times)


# ---- camera timeouts -------------------------------------------------------------------------


def test_camera_timeouts_are_retried_a_bounded_number_of_times():
    def flaky(station):
        station.camera.fail_next = 2  # the calibration capture and its first retry time out

    ep, robot, _ = run(task=TaskConfig(capture_retries=2), station_extra=flaky)
    assert ep.outcome == "flat" and kinds(ep).count("capture_failed") == 2 and robot.pressed
    ep, robot, _ = run(task=TaskConfig(capture_retries=1), station_extra=flaky)
    assert ep.outcome == "perception_failed" and "no frame" in ep.reason and not robot.pressed
