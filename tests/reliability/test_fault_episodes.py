"""Whole episodes on the simulated station under each injected fault: safe end, fault and response
in the log. Short episodes (a few presses) keep this file to seconds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pinsa.config import FaultConfig, StationConfig, TaskConfig
from pinsa.loop import OUTCOMES, run_episode
from pinsa.perception.pipeline import CameraPerception, FrameRejectedError
from pinsa.run import episode_to_dict, simulate_episode
from pinsa.sim.station import build_sim_station
from pinsa.strategies import StrategyContext, make_strategy

TASK = TaskConfig(max_presses=3, max_press_failures=2)


def episode(seed=0, task=TASK, **rates):
    cfg = StationConfig(task=task, faults=FaultConfig(**rates))
    return simulate_episode(cfg, "greedy", seed)


def kinds(sim):
    return [e.kind for e in sim.episode.events]


def safe(sim):
    """Ended with a known outcome, the arm at Home, the dough's volume kept."""
    return (
        sim.episode.outcome in OUTCOMES
        and abs(sim.volume_end_m3 - sim.volume_start_m3) <= 1e-9 * sim.volume_start_m3
    )


def test_with_every_rate_zero_the_episode_is_bit_identical_to_no_fault_layer(need_gl):
    cfg = StationConfig(task=TaskConfig(max_presses=2))
    docs = []
    for inject in (False, True):
        rng = np.random.default_rng(5)
        st = build_sim_station(cfg, rng, inject_faults=inject)
        strategy = make_strategy("greedy", StrategyContext(workspace_m=cfg.board.workspace_m))
        with st:
            ep = run_episode(st, strategy, cfg, rng)
        assert (st.faults is not None) == inject
        docs.append((ep, st.truth.h_m.copy()))
    (a, ha), (b, hb) = docs
    np.testing.assert_array_equal(ha, hb)
    assert [s.height_m for s in a.scans] == [s.height_m for s in b.scans]
    assert [(p.xy_m, p.duration_s) for s in a.scans for p in s.presses] == [
        (p.xy_m, p.duration_s) for s in b.scans for p in s.presses
    ]
    assert a.duration_s == b.duration_s and a.events == b.events == ()


def test_camera_timeouts_are_retried_then_end_perception_failed(need_gl):
    sim = episode(camera_timeout=0.5, seed=2)
    k = kinds(sim)
    assert "fault:camera_timeout" in k and "capture_failed" in k and safe(sim)
    sim = episode(camera_timeout=1.0)
    assert sim.episode.outcome == "perception_failed" and "no frame" in sim.episode.reason
    assert sim.episode.presses == 0 and safe(sim)


def test_empty_frames_are_never_measured(need_gl):
    sim = episode(empty_frame=1.0)
    # the black image hides the markers, and no frame ever has depth
    assert sim.episode.outcome == "perception_failed" and sim.episode.presses == 0
    sim = episode(empty_frame=0.5, seed=1)
    rejected = [e.message for e in sim.episode.events if e.kind == "frame_rejected"]
    assert rejected and all("an empty frame" in m for m in rejected) and safe(sim)
    assert all(s.state.n_points > 1000 for s in sim.episode.scans)


def test_partial_frames_are_rejected_not_measured(need_gl):
    sim = episode(partial_frame=1.0, partial_frame_area=0.8)
    ep = sim.episode
    assert ep.outcome == "perception_failed" and ep.presses == 0
    assert "has depth" in ep.reason and kinds(sim).count("frame_rejected") == 3


def test_noise_bursts_are_rejected_not_measured(need_gl):
    sim = episode(noise_burst=1.0)
    ep = sim.episode
    assert ep.outcome == "perception_failed" and ep.presses == 0
    assert "under the board" in ep.reason
    sim = episode(noise_burst=0.3, seed=3)
    assert safe(sim) and sim.episode.outcome == "max_presses"


def test_hidden_markers_need_a_kept_calibration(need_gl, tmp_path):
    sim = episode(marker_hidden=1.0)
    assert sim.episode.outcome == "perception_failed" and sim.episode.presses == 0
    assert "no last good calibration" in sim.episode.reason
    kept = dataclasses.replace(TASK, calibration_file=str(tmp_path / "cal.json"))
    episode(task=kept)  # a healthy start keeps the calibration
    sim = episode(task=kept, marker_hidden=1.0)
    assert "calibration_fallback" in kinds(sim) and sim.episode.calibration_source == "file"
    assert sim.episode.outcome == "max_presses" and sim.episode.presses == 3


@pytest.mark.parametrize("fault", ["press_stop", "motion_timeout"])
def test_failed_presses_go_home_then_rescan_then_abort(need_gl, fault):
    sim = episode(**{fault: 1.0})
    ep = sim.episode
    assert ep.outcome == "aborted" and "2 of 2" in ep.reason and safe(sim)
    k = kinds(sim)
    assert k.count("press_failed") == 2 and k.count("press_recovered") == 2
    assert k.count("press_retry") == 1
    assert "not_home" not in k  # Home right after the stop, not only when the next scan needs it
    # a fresh scan between the two failures: the second press came from a new state
    assert ep.n_scans == 2 and all(len(s.presses) == 1 for s in ep.scans)


def test_a_dough_pushed_out_of_the_roi_ends_aborted(need_gl):
    sim = episode(dough_pushed=1.0)
    ep = sim.episode
    assert ep.outcome == "aborted" and "ROI" in ep.reason and ep.presses == 1 and safe(sim)
    k = kinds(sim)
    assert k.index("fault:dough_pushed") < k.index("dough_outside_roi")


def test_the_episode_log_records_faults_and_responses(need_gl):
    sim = episode(press_stop=1.0)
    doc = episode_to_dict(sim)
    logged = [e["kind"] for e in doc["events"]]
    assert "fault:press_stop" in logged and "press_failed" in logged
    assert logged.index("fault:press_stop") < logged.index("press_failed")


# ---- the frame checks on a real rendered frame -----------------------------------------------


@pytest.fixture(scope="module")
def frame_and_calibration(gl_ok):
    if not gl_ok:
        pytest.skip("no headless OpenGL context")
    cfg = StationConfig()
    st = build_sim_station(cfg, np.random.default_rng(0))
    perception = CameraPerception(cfg)
    with st:
        frame = st.camera.capture()
        cal = perception.calibrate(frame)
    return perception, frame, cal


def test_a_healthy_frame_passes_the_checks(frame_and_calibration):
    perception, frame, cal = frame_and_calibration
    perception.check_frame(frame, cal)
    assert perception.roi_pixels(frame, cal).size > 20000


def test_a_frame_with_part_of_the_roi_dropped_is_rejected(frame_and_calibration):
    perception, frame, cal = frame_and_calibration
    depth = frame.depth_m.copy()
    points = frame.points_m.copy()
    idx = perception.roi_pixels(frame, cal)
    drop = idx[: idx.size // 5]  # 20 % of the ROI's pixels
    depth.reshape(-1)[drop] = 0.0
    points.reshape(-1, 3)[drop] = 0.0
    cut = dataclasses.replace(frame, depth_m=depth, points_m=points)
    with pytest.raises(FrameRejectedError, match="has depth"):
        perception.check_frame(cut, cal)


def test_a_noisy_frame_is_rejected(frame_and_calibration):
    perception, frame, cal = frame_and_calibration
    rng = np.random.default_rng(0)
    scale = 1.0 + (0.02 * rng.standard_normal(frame.depth_m.shape)).astype(np.float32)
    noisy = dataclasses.replace(
        frame, depth_m=frame.depth_m * scale, points_m=frame.points_m * scale[..., None]
    )
    with pytest.raises(FrameRejectedError, match="under the board"):
        perception.check_frame(noisy, cal)
