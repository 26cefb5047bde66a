"""Flat means flat: a flat H is confirmed by a fused burst and a margin before the episode ends.

The scripted perception here knows the dough's true height and reads it as a camera does: one
frame ``single_low_m`` low with a 0.4 mm standard error, a fused burst ``fused_low_m`` low with a
0.15 mm one, and the fused state's highest point elsewhere, so a plan made from it shows.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fakes import FakeRobot, ScriptedPerception, fake_station, make_state
from pinsa.config import StationConfig, TaskConfig, load_station
from pinsa.errors import ConfigError, PerceptionError
from pinsa.loop import run_episode
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.task import NEAR_FLAT_BAND_M, Task

CTX = StrategyContext(workspace_m=(-0.19, 0.19, -0.19, 0.19))
FUSED_XY = (0.01, 0.02)
#: the rule these scripts are worked out for: margin = 2 x 0.15 mm + 0.3 mm = 0.6 mm
RULE = {"confirm_frames": 5, "flat_margin_sigma": 2.0, "flat_bias_m": 0.0003}


class CameraLike(ScriptedPerception):
    """True H falls ``drop_m`` a press; a frame reads it low, a fused burst less so."""

    def __init__(
        self,
        robot: FakeRobot,
        h0_m: float,
        drop_m: float = 0.005,
        single_low_m: float = 0.001,
        fused_low_m: float = 0.0,
        fail_bursts: int = 0,
    ) -> None:
        super().__init__(robot, h0_m=h0_m, drop_m=drop_m)
        self.single_low_m, self.fused_low_m = single_low_m, fused_low_m
        self.fail_bursts = fail_bursts
        self.bursts: list[int] = []

    def true_height_m(self) -> float:
        return self.h0_m - self.drop_m * len(self.robot.pressed)

    def measure(self, frame, calibration, rng, burst=()):
        h = self.true_height_m()
        if not burst:
            return dataclasses.replace(make_state(h - self.single_low_m), height_se_m=0.0004)
        self.bursts.append(1 + len(burst))
        if self.fail_bursts > 0:
            self.fail_bursts -= 1
            raise PerceptionError("no dough above the board plane")
        state = make_state(h - self.fused_low_m, highest=FUSED_XY)
        return dataclasses.replace(state, height_se_m=0.00015)


def _run(task: TaskConfig, **perc_kw):
    station, cam, robot = fake_station()
    perception = CameraLike(robot, **perc_kw)
    with station:
        ep = run_episode(
            station,
            make_strategy("greedy", CTX),
            StationConfig(task=task),
            np.random.default_rng(0),
            perception=perception,
        )
    return ep, robot, cam, perception


def kinds(ep):
    return [e.kind for e in ep.events]


# ---- the loop -------------------------------------------------------------------------------


def test_the_paper_rule_stops_on_a_single_frame_that_reads_low():
    # true 25.5 mm reads 24.5 mm on one frame: the paper's rule calls it flat
    ep, _, _, perception = _run(TaskConfig(confirm_frames=0), h0_m=0.0505)
    assert ep.outcome == "flat" and ep.presses == 5
    assert perception.true_height_m() > 0.025  # not truly flat
    assert perception.bursts == []


def test_a_flat_frame_the_burst_does_not_confirm_goes_on_pressing():
    ep, robot, _, perception = _run(TaskConfig(**RULE), h0_m=0.0505)
    # the 25.5 mm dough read 24.5 mm on one frame, 25.5 mm fused: not flat, one more press
    assert ep.outcome == "flat" and ep.presses == 6
    assert perception.true_height_m() <= 0.025
    unconfirmed = ep.scans[5]
    assert unconfirmed.confirm_frames == 5 and unconfirmed.frames == 5
    assert unconfirmed.first_height_m == pytest.approx(0.0245)
    assert unconfirmed.height_m == pytest.approx(0.0255)  # the record holds the fused H
    assert "flat_unconfirmed" in kinds(ep)
    # the strategy planned from the confirmed state (its highest point), not the single frame
    assert robot.pressed[-1].xy_m == FUSED_XY
    # the dough is near H_th now: the next scan is a burst that decides by itself
    last = ep.scans[-1]
    assert last.frames == 5 and last.confirm_frames == 0 and math.isnan(last.first_height_m)
    assert perception.bursts == [5, 5]


def test_a_confirmed_flat_stops_and_the_burst_is_charged_to_the_clock():
    task = TaskConfig(**RULE)
    # true 24 mm: one frame reads 23 mm, the burst 24 mm + 0.6 mm margin <= 25 mm
    ep, *_ = _run(task, h0_m=0.049)
    assert ep.outcome == "flat" and ep.presses == 5 and "margin" in ep.reason
    last = ep.scans[-1]
    assert last.confirm_frames == 5 and last.height_m == pytest.approx(0.024)
    assert "flat_confirmed" in kinds(ep)
    # the burst's five frames (1/30 s each) and a second processing charge (0.5 s)
    assert last.capture_s == pytest.approx(6 / 30)
    assert last.processing_s == pytest.approx(2 * 0.5)
    assert math.isclose(ep.press_time_s + ep.scan_time_s, ep.duration_s, rel_tol=1e-9)
    paper, *_ = _run(TaskConfig(confirm_frames=0), h0_m=0.049)
    assert paper.presses == 5
    assert ep.duration_s - paper.duration_s == pytest.approx(5 / 30 + 0.5)


def test_a_flat_within_the_margin_is_not_taken():
    # true 24.7 mm: fused 24.7 + 2 x 0.15 + 0.3 = 25.3 mm > 25 mm; one more press
    ep, *_ = _run(TaskConfig(**RULE), h0_m=0.0497)
    assert ep.outcome == "flat" and ep.presses == 6
    assert "flat_unconfirmed" in kinds(ep)


def test_a_confirming_burst_that_fails_never_ends_flat():
    # the burst fails on every attempt: not flat, a press more, then a good burst scan
    ep, *_ = _run(TaskConfig(**RULE, capture_retries=2), h0_m=0.049, fail_bursts=3)
    assert ep.outcome == "flat" and ep.presses == 6
    assert kinds(ep).count("segmentation_failed") == 3
    assert any(e.kind == "flat_unconfirmed" and "burst failed" in e.message for e in ep.events)
    assert ep.scans[5].confirm_frames == 0  # the unconfirmed scan keeps its own state
    assert math.isclose(ep.press_time_s + ep.scan_time_s, ep.duration_s, rel_tol=1e-9)


def test_a_burst_scan_that_fails_ends_perception_failed():
    ep, robot, _, _ = _run(TaskConfig(**RULE, capture_retries=1), h0_m=0.049, fail_bursts=100)
    assert ep.outcome == "perception_failed" and robot.at_home


def test_near_h_th_every_scan_is_a_burst():
    # true 27.5 mm reads 26.5 mm: within NEAR_FLAT_BAND_M of H_th, so the next scans are bursts
    ep, *_ = _run(TaskConfig(**RULE), h0_m=0.0315, drop_m=0.002)
    frames = [s.frames for s in ep.scans]
    near = 0.025 + NEAR_FLAT_BAND_M
    first_near = next(i for i, s in enumerate(ep.scans) if s.height_m <= near)
    assert first_near == 2
    assert all(f == 1 for f in frames[: first_near + 1])
    assert all(f == 5 for f in frames[first_near + 1 :])
    assert not any(s.confirm_frames for s in ep.scans)  # no separate confirmation needed
    assert ep.outcome == "flat"


def test_a_perception_without_a_standard_error_keeps_the_paper_rule():
    station, _, robot = fake_station()
    perception = ScriptedPerception(robot, h0_m=0.05, drop_m=0.005)  # NaN SE, no bursts
    with station:
        ep = run_episode(
            station,
            make_strategy("greedy", CTX),
            StationConfig(task=TaskConfig(**RULE)),
            np.random.default_rng(0),
            perception=perception,
        )
    assert ep.outcome == "flat" and ep.presses == 5 and ep.final_height_m == 0.025


def test_the_stall_window_compares_heights_measured_alike():
    # true H stops falling at 26 mm: single frames read 25.5, bursts 26.0 (a jump up on the
    # switch that must not count); a stall needs stall_scans bursts in a row
    task = TaskConfig(**RULE, stall_scans=3)
    ep, _, _, _ = _run(task, h0_m=0.026, drop_m=0.0, single_low_m=0.0005)
    assert ep.outcome == "stalled"
    assert [s.frames for s in ep.scans] == [1, 5, 5, 5]


# ---- the rules --------------------------------------------------------------------------------


def test_task_margin_and_confirmation():
    task = Task(TaskConfig(confirm_frames=5, flat_margin_sigma=2.0, flat_bias_m=0.0003))
    assert task.flat_margin(0.0002) == pytest.approx(0.0007)
    assert task.flat_margin(math.nan) == 0.0
    assert task.needs_confirmation(0.0249, 0.0004, frames=1)
    assert not task.needs_confirmation(0.0251, 0.0004, frames=1)  # not flat by any rule
    assert not task.needs_confirmation(0.0249, 0.0004, frames=5)  # a burst decides itself
    assert not task.needs_confirmation(0.0249, math.nan, frames=1)  # no SE: the paper's rule
    assert task.outcome([0.0249], 0, 0.0004, frames=1) is None  # undecided: never flat
    assert task.outcome([0.0242], 0, 0.0002, frames=5)[0] == "flat"
    paper = Task(TaskConfig(confirm_frames=0))
    assert paper.outcome([0.025], 0, 0.0004, frames=1)[0] == "flat"
    assert not paper.needs_confirmation(0.024, 0.0004, frames=1)


# ---- the station file -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("lines", "needle"),
    [
        ("confirm_frames = 1", "confirm_frames = 1 confirms a frame"),
        ("confirm_frames = 31", "confirm_frames = 31 must be 0"),
        ("flat_margin_sigma = -1.0", "flat_margin_sigma must be in [0, 10]"),
        ("flat_bias_m = 0.03", "flat_bias_m = 0.03 m must be >= 0 and below"),
        ("target_ellipse_m = [0.1, 0.2]", "a >= b"),
        ("target_ellipse_m = [0.2]", "two positive full axis lengths"),
        ("target_ellipse_m = [0.2, -0.1]", "two positive full axis lengths"),
        ("target_ellipse_m = [0.8, 0.3]", "longer than the board's shorter side"),
    ],
)
def test_bad_task_settings_are_one_line_errors(tmp_path, lines, needle):
    path = tmp_path / "station.toml"
    path.write_text(f"[task]\n{lines}\n")
    with pytest.raises(ConfigError) as info:
        load_station(path)
    message = str(info.value)
    assert needle in message and "\n" not in message and str(path) in message


def test_good_task_settings_load(tmp_path):
    path = tmp_path / "station.toml"
    path.write_text("[task]\nconfirm_frames = 0\ntarget_ellipse_m = [0.3, 0.2]\n")
    task = load_station(path).task
    assert task.confirm_frames == 0 and task.target_ellipse_m == (0.3, 0.2)
    assert TaskConfig().target_ellipse_m == ()  # no target by default


# ---- on the simulated station -------------------------------------------------------------------


@pytest.mark.slow
def test_a_simulated_episode_stops_on_a_confirmed_scan_and_reports_its_shape(need_gl):
    from pinsa.run import RunJob, RunResult, episode_to_dict, simulate_episode
    from pinsa.station.layout import CameraConfig

    config = StationConfig(
        camera=CameraConfig(renderer="fast"),
        task=TaskConfig(confirm_frames=5, target_ellipse_m=(0.24, 0.18)),
    )
    sim = simulate_episode(config, "twin-search", 3)
    ep = sim.episode
    assert ep.outcome == "flat" and "margin" in ep.reason
    assert ep.scans[-1].frames == 5  # the stop was decided on a fused burst
    assert sim.true_flat == (sim.true_final_height_m <= 0.025)
    assert ep.shape is not None and sim.true_shape is not None
    assert ep.shape.footprint_area_m2 == pytest.approx(sim.true_shape.footprint_area_m2, rel=0.15)
    assert 0.0 < ep.shape.iou <= 1.0 and 0.0 < sim.true_shape.iou <= 1.0
    doc = episode_to_dict(sim)
    assert set(doc["shape"]) == {"footprint_area_m2", "aspect_ratio", "thickness_std_m", "iou"}
    assert doc["truth"]["flat"] == sim.true_flat and doc["truth"]["shape"]["iou"] > 0
    assert doc["per_scan"][-1]["frames"] == 5 and doc["per_scan"][0]["height_se_m"] > 0
    summary = RunResult(RunJob(strategy="twin-search", seed=3), sim, None).summary()
    shape_line = next(line for line in summary.splitlines() if "shape" in line)
    assert "measured" in shape_line and "true" in shape_line and "IoU" in shape_line
