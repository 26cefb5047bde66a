"""``CameraPerception`` on the ROI's pixels, fused bursts, H's standard error, the loop's burst."""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np
import pytest
from perception_scenes import GRID_X, GRID_Y, extrinsics_error

from fakes import ScriptedPerception, fake_station
from pinsa.config import StationConfig
from pinsa.errors import InputError
from pinsa.loop import run_episode
from pinsa.perception.measure import measure
from pinsa.perception.pipeline import CameraPerception, FrameRejectedError
from pinsa.perception.segment import segment_dough
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.testing.clouds import (
    Artifacts,
    cloud_from_depth,
    default_view,
    dome_heights,
    render_depth,
    sensor_depth,
)
from pinsa.types import Calibration, Frame

CFG = StationConfig()
T_TRUE, K = default_view()
T_USED = extrinsics_error() @ T_TRUE


@lru_cache(maxsize=2)
def _scene(peak_m: float = 0.05) -> tuple[np.ndarray, float]:
    """Exact depth of one static dough, and its true peak."""
    h = dome_heights(GRID_X, GRID_Y, center_xy_m=(0.01, 0.02), yaw_rad=0.4, peak_m=peak_m)
    depth = render_depth(h, GRID_X, GRID_Y, T_TRUE, K)
    depth.setflags(write=False)
    return depth, float(h.max())


def _frame(depth: np.ndarray) -> Frame:
    d = np.asarray(depth, dtype=np.float32)
    return Frame(d, cloud_from_depth(d, K), np.zeros(d.shape, np.uint8), K, 0.0)


def _noisy(rng: np.random.Generator, noise_m: float = 0.0015) -> Frame:
    return _frame(sensor_depth(_scene()[0], rng, noise_m))


def _cal(T: np.ndarray = T_USED) -> Calibration:
    return Calibration(T.copy(), T.copy(), 0.1, (0, 1))


def test_measure_is_bit_for_bit_the_whole_frame_s_segmentation():
    frame, cal = _noisy(np.random.default_rng(0)), _cal()
    state = CameraPerception(CFG).measure(frame, cal, np.random.default_rng(5))
    whole = measure(segment_dough(frame.points_m, cal.T_board_camera, CFG.perception,
                                  np.random.default_rng(5)))  # fmt: skip
    assert np.array_equal(state.cloud.points_m, whole.cloud.points_m)
    assert state.cloud.plane == whole.cloud.plane
    assert (state.height_m, state.highest_xy_m, state.centroid_xy_m, state.axis_xy) == (
        whole.height_m, whole.highest_xy_m, whole.centroid_xy_m, whole.axis_xy,
    )  # fmt: skip


def test_the_pixels_are_worked_out_once_per_calibration():
    perception, frame = CameraPerception(CFG), _noisy(np.random.default_rng(0))
    cal = _cal()
    first = perception.roi_pixels(frame, cal)
    assert perception.roi_pixels(frame, cal) is first  # cached for this calibration object
    moved = _cal(make_shift(0.05) @ T_USED)
    assert not np.array_equal(perception.roi_pixels(frame, moved), first)
    # an equal calibration is another object: worked out again, to the same pixels
    again = perception.roi_pixels(frame, _cal())
    assert again is not first and np.array_equal(again, first)
    pinhole_wider = dataclasses.replace(frame, intrinsics=dataclasses.replace(K, fx=450.0))
    assert perception.roi_pixels(pinhole_wider, cal).size != first.size


def make_shift(x_m: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x_m
    return T


def test_one_frame_gives_h_a_standard_error_of_the_depth_noise():
    perception, cal = CameraPerception(CFG), _cal()
    noisy = perception.measure(_noisy(np.random.default_rng(1)), cal, np.random.default_rng(0))
    assert 1e-4 < noisy.height_se_m < 2e-3  # 1.5 mm noise at 1 m, H the 2nd of several points
    exact = perception.measure(_frame(_scene()[0]), cal, np.random.default_rng(0))
    assert exact.height_se_m < 0.2 * noisy.height_se_m


def test_a_fused_burst_is_less_noisy_and_says_so():
    perception, cal = CameraPerception(CFG), _cal()
    rng = np.random.default_rng(2)
    one = perception.measure(_noisy(rng), cal, np.random.default_rng(0))
    frames = [_noisy(rng) for _ in range(6)]
    fused = perception.measure(frames[0], cal, np.random.default_rng(0), frames[1:])
    assert np.isfinite(fused.height_se_m)
    # sqrt(6) less noise: the standard error falls with it (within the estimate's own spread)
    assert 0.2 < fused.height_se_m / one.height_se_m < 0.7
    assert abs(fused.height_m - _scene()[1]) < 1.5e-3
    assert fused.n_points > 0.9 * one.n_points


def test_a_dropped_frame_in_a_burst_is_outvoted_two_are_not():
    perception, cal = CameraPerception(CFG), _cal()
    rng = np.random.default_rng(3)
    good = [_noisy(rng) for _ in range(2)]
    empty = _frame(np.zeros((K.height, K.width), np.float32))
    state = perception.measure(good[0], cal, np.random.default_rng(0), (empty, good[1]))
    assert abs(state.height_m - _scene()[1]) < 3e-3
    # two of three frames without depth: no pixel has a majority
    with pytest.raises(FrameRejectedError, match="no valid depth at all"):
        perception.measure(good[0], cal, np.random.default_rng(0), (empty, empty))
    half = np.array(good[1].depth_m)
    half[K.height // 3 :] = 0.0
    cut = _frame(half)
    with pytest.raises(FrameRejectedError, match="of the board ROI has depth"):
        perception.measure(good[0], cal, np.random.default_rng(0), (cut, cut))


def test_a_burst_from_two_cameras_is_refused():
    perception, frame = CameraPerception(CFG), _noisy(np.random.default_rng(4))
    other = dataclasses.replace(frame, intrinsics=dataclasses.replace(K, fx=500.0))
    with pytest.raises(InputError, match="a burst is one camera's frames"):
        perception.measure(frame, _cal(), np.random.default_rng(0), (other,))


def test_flying_pixels_and_outliers_do_not_survive_the_fusion():
    perception, cal = CameraPerception(CFG), _cal()
    rng = np.random.default_rng(5)
    art = Artifacts(dropout=0.01, outliers=0.01, flying=0.5)
    frames = [_frame(sensor_depth(_scene()[0], rng, 0.0015, art)) for _ in range(5)]
    view = perception._view(K, cal)
    exact = np.take(_scene()[0].astype(np.float32), view.box.index)
    from pinsa.perception.fusion import fuse_depths

    fused = fuse_depths(np.stack([np.take(f.depth_m, view.box.index) for f in frames]))
    ok = (fused.depth_m > 0) & (exact > 0)
    err = np.abs(fused.depth_m[ok] - exact[ok])
    one = np.abs(np.take(frames[0].depth_m, view.box.index) - exact)[ok]
    assert np.mean(one > 0.01) > 0.005 > np.mean(err > 0.01)  # 1 % outliers in one frame


class _BurstPerception(ScriptedPerception):
    """Records what the loop hands to ``measure``."""

    def __init__(self, robot):
        super().__init__(robot, h0_m=0.045, drop_m=0.01)
        self.bursts = []

    def measure(self, frame, calibration, rng, burst=None):
        self.bursts.append(None if burst is None else len(burst))
        return super().measure(frame, calibration, rng)


@pytest.mark.parametrize("n_frames", [1, 3])
def test_the_loop_captures_scan_frames_per_scan_and_hands_them_over(n_frames):
    station, cam, robot = fake_station()
    perception = _BurstPerception(robot)
    cfg = CFG.replace(perception=dataclasses.replace(CFG.perception, scan_frames=n_frames))
    strategy = make_strategy("greedy", StrategyContext(workspace_m=(-0.19, 0.19, -0.19, 0.19)))
    with station:
        ep = run_episode(station, strategy, cfg, np.random.default_rng(0), perception=perception)
    assert ep.outcome == "flat" and ep.n_scans == 3
    # one frame (no burst argument at all) or the first frame plus a burst of n - 1
    assert perception.bursts == [None if n_frames == 1 else n_frames - 1] * 3
    assert cam.captures == 1 + 3 * n_frames  # the calibration's frame, then the scans'
    assert all(s.capture_s == pytest.approx(n_frames / 30) for s in ep.scans)
