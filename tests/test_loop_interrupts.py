"""Ctrl-C, a press stopped short of the board, a camera that stops answering (issue 22, 6 7 10).

On a scripted station: what the episode's record says happened, and what the operator must do.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fakes import FakeCamera, FakeRobot, ScriptedPerception
from pinsa.config import StationConfig, TaskConfig
from pinsa.errors import HardwareError
from pinsa.loop import (
    INTERRUPTED,
    OUTCOMES,
    EpisodeInterrupted,
    capture_retry_delay_s,
    run_episode,
    where_the_press_stopped,
)
from pinsa.station.base import SimClock, Station
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.types import PressResult

CTX = StrategyContext(workspace_m=(-0.19, 0.19, -0.19, 0.19))


@dataclasses.dataclass(frozen=True)
class Stopped(PressResult):
    """What a force-guarded robot returns (``pinsa.backends.doosan.robot.StoppedPress``)."""

    stop_height_m: float = float("nan")


class ScriptedRobot(FakeRobot):
    """A FakeRobot whose n-th press (1-based) or Home does what the test says."""

    def __init__(self, clock, on_press=None, on_home=None):
        super().__init__(clock)
        self.on_press = on_press or {}
        self.on_home = on_home or {}
        self.press_calls = 0
        self.home_calls = 0

    def _press(self, point, approach_world, bottom_world, yaw_world_rad):
        self.press_calls += 1
        act = self.on_press.get(self.press_calls)
        if act is not None:
            self._at_home = False
            return act(point)
        return super()._press(point, approach_world, bottom_world, yaw_world_rad)

    def _home(self):
        self.home_calls += 1
        act = self.on_home.get(self.home_calls)
        if act is not None:
            self._at_home = False
            return act()
        return super()._home()


def _episode(robot_kw=None, perception_kw=None, camera=None, robots=None):
    clock = SimClock(processing_s=0.5)
    robot = ScriptedRobot(clock, **(robot_kw or {}))
    if robots is not None:
        robots.append(robot)  # for a test whose episode raises
    station = Station(camera(clock) if camera else FakeCamera(clock), robot, clock)
    perception = ScriptedPerception(robot, **{"h0_m": 0.05, **(perception_kw or {})})
    with station:
        ep = run_episode(
            station,
            make_strategy("greedy", CTX),
            StationConfig(task=TaskConfig(max_press_failures=1)),
            np.random.default_rng(0),
            perception=perception,
        )
    return ep, robot


def _interrupt(message=""):
    def act(*_):
        raise KeyboardInterrupt(message) if message else KeyboardInterrupt

    return act


# ---- Ctrl-C ---------------------------------------------------------------------------------


def test_ctrl_c_mid_press_keeps_every_press_and_says_to_jog_the_arm_clear():
    said = "the arm was stopped mid-press (move_stop sent)"
    with pytest.raises(EpisodeInterrupted) as info:
        _episode({"on_press": {3: _interrupt(said)}})
    ep = info.value.episode
    assert isinstance(info.value, KeyboardInterrupt)  # a caller that knows nothing of it stops
    assert ep.outcome == INTERRUPTED and INTERRUPTED not in OUTCOMES
    presses = [p for s in ep.scans for p in s.presses]
    assert [p.ok for p in presses] == [True, True, False] and ep.presses == 3
    assert presses[-1].message == f"interrupted (Ctrl-C): {said}"
    assert ep.reason.startswith("Ctrl-C during press 3 at (+0.0, +0.0) mm: " + said)
    assert "jog it clear (straight up, then Home) on the teach pendant" in ep.reason
    assert str(info.value) == ep.reason
    assert [e.kind for e in ep.events][-1] == "interrupted"


def test_ctrl_c_mid_press_moves_nothing_more():
    robots: list[ScriptedRobot] = []
    with pytest.raises(EpisodeInterrupted) as info:
        _episode({"on_press": {2: _interrupt()}}, robots=robots)
    assert robots[0].home_calls == 2 and robots[0].press_calls == 2  # no Home after Ctrl-C
    # a robot that said nothing of its stop: the loop's own words
    assert "Ctrl-C during press 2 at" in info.value.episode.reason
    assert "the arm was stopped mid-press; the hand may be in the dough" in str(info.value)


def test_ctrl_c_with_the_arm_at_home_says_nothing_was_moving():
    class InterruptedCamera(FakeCamera):
        def _capture(self, timeout_s):
            if self.captures == 3:  # the calibration and two scans went well
                raise KeyboardInterrupt
            return super()._capture(timeout_s)

    with pytest.raises(EpisodeInterrupted) as info:
        _episode(camera=InterruptedCamera)
    ep = info.value.episode
    assert ep.reason == "Ctrl-C with the arm at Home: nothing was moving"
    assert ep.presses == 2 and all(p.ok for s in ep.scans for p in s.presses)


def test_ctrl_c_on_the_way_home_says_so():
    said = "the arm was stopped on its way Home (move_stop sent)"
    with pytest.raises(EpisodeInterrupted) as info:
        _episode({"on_home": {2: _interrupt(said)}})  # the first Home after a press
    ep = info.value.episode
    assert ep.reason == f"Ctrl-C on the way Home: {said}; jog it Home on the teach pendant " + (
        "before the next run"
    )
    assert ep.presses == 1 and ep.scans[-1].presses[0].ok


def test_ctrl_c_on_the_last_way_home_keeps_the_outcome_reached():
    def fault(point):
        raise HardwareError("motion timeout")

    # Home 1 before the first scan, 2 after press 1; press 2 faults, Home 3 is the last one
    with pytest.raises(EpisodeInterrupted) as info:
        _episode({"on_press": {2: fault}, "on_home": {3: _interrupt()}})
    ep = info.value.episode
    assert ep.reason.startswith("Ctrl-C on the way Home after the episode ended aborted: ")
    assert [p.ok for s in ep.scans for p in s.presses] == [True, False]


# ---- a press stopped short of the board -----------------------------------------------------


@pytest.mark.parametrize(
    ("height_m", "says"),
    [
        (0.020, "that is within the dough (measured H = 50.0 mm): the dough is stiffer"),
        (0.060, "that is 10.0 mm above the dough's measured top (H = 50.0 mm): the hand met "),
        (0.002, "that is near the board (within 3 mm): the fingertip was all but down"),
    ],
    ids=["in-the-dough", "above-the-dough", "near-the-board"],
)
def test_a_press_stopped_short_says_what_the_hand_met(height_m, says):
    message = f"contact force 85.0 N passed the 80 N limit with the TCP {height_m * 1000:.1f} mm"

    def stop(point):
        return Stopped(point, False, 1.0, message, stop_height_m=height_m)

    ep, _ = _episode({"on_press": {1: stop}})
    assert ep.outcome == "aborted"
    (press,) = [p for s in ep.scans for p in s.presses]
    assert press.message == f"{message}: " + where_the_press_stopped(height_m, 0.05)
    assert says in press.message and says in ep.reason
    if height_m != 0.020:
        assert "stiffer" not in ep.reason  # the dough is not blamed for what it did not do


def test_a_failed_press_without_a_stop_height_is_told_as_the_robot_told_it():
    def stop(point):
        return PressResult(point, False, 1.0, "protective stop")

    ep, _ = _episode({"on_press": {1: stop}})
    assert ep.reason.endswith("allowed): protective stop")


# ---- a camera that stops answering ----------------------------------------------------------


def test_no_frame_says_the_cameras_last_error_and_the_sim_retries_at_once():
    class LostCamera(FakeCamera):
        def _capture(self, timeout_s):
            if self.captures >= 2:
                self.clock.advance(1.0)
                raise HardwareError("camera 0: lost while reading a frame (K4AException)")
            return super()._capture(timeout_s)

    ep, _ = _episode(camera=LostCamera)
    assert ep.outcome == "perception_failed"
    assert ep.reason == (
        "no frame from the camera after 3 attempts: camera 0: lost while reading a frame "
        "(K4AException)"
    )
    failed = [e for e in ep.events if e.kind == "capture_failed"]
    # on the simulated clock the retries are not spaced: its timings stay as they were
    assert len(failed) == 3 and not any("trying again" in e.message for e in failed)
    assert np.diff([e.time_s for e in failed]).tolist() == [1.0, 1.0]


def test_capture_retries_back_off_to_a_cap():
    assert [capture_retry_delay_s(n) for n in range(1, 7)] == [0.25, 0.5, 1.0, 2.0, 2.0, 2.0]
