"""Fusing a scan's burst of depth frames per pixel, and the station file's ``scan_frames``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pinsa.config import PerceptionConfig, StationConfig, load_station, to_toml
from pinsa.errors import ConfigError, InputError
from pinsa.perception.fusion import (
    FUSION_TOL_M,
    _network,
    _sorted_rows,
    check_burst,
    fuse_depths,
)
from pinsa.types import Frame, Intrinsics


@pytest.mark.parametrize("n", range(1, 19))
def test_the_sorting_network_sorts_every_column(n):
    rng = np.random.default_rng(n)
    z = rng.random((n, 300)).astype(np.float32)
    z[rng.random(z.shape) < 0.2] = np.inf  # invalid samples
    z[:, :5] = 0.5  # ties
    np.testing.assert_array_equal(np.stack(_sorted_rows(z)), np.sort(z, axis=0))
    assert all(a < b < n for a, b in _network(n))


def test_one_frame_is_the_frame_itself():
    d = np.array([[1.0, 0.0], [0.5, np.nan]], np.float32)
    fused = fuse_depths(d[None])
    np.testing.assert_array_equal(fused.depth_m, [[1.0, 0.0], [0.5, 0.0]])
    assert fused.count.tolist() == [[1, 0], [1, 0]] and np.isnan(fused.se_m).all()


def test_a_flying_sample_is_rejected_and_the_rest_averaged():
    burst = np.array([[1.000], [1.002], [1.060], [0.999], [1.001]], np.float32)
    fused = fuse_depths(burst)
    assert fused.count[0] == 4
    assert fused.depth_m[0] == pytest.approx(1.0005, abs=1e-6)
    assert fused.se_m[0] == pytest.approx(np.std([1.0, 1.002, 0.999, 1.001], ddof=1) / 2, rel=1e-3)


def test_a_pixel_the_burst_does_not_agree_on_is_invalid():
    burst = np.array(
        [
            [1.0, 1.0, 0.0, 1.0],
            [0.0, 1.1, 0.0, 1.0],
            [0.0, 1.2, np.inf, np.nan],
        ],
        np.float32,
    )
    fused = fuse_depths(burst)
    # seen once of three; three depths 10 cm apart; never seen; seen twice alike
    assert fused.depth_m.tolist() == [0.0, 0.0, 0.0, 1.0]
    assert fused.count.tolist() == [0, 0, 0, 2]


def test_fusing_n_frames_cuts_the_noise_by_sqrt_n_and_says_so():
    rng = np.random.default_rng(0)
    sigma, n = 0.0015, 9
    truth = rng.uniform(0.8, 1.2, 20000).astype(np.float32)
    burst = truth + sigma * rng.standard_normal((n, truth.size)).astype(np.float32)
    burst[rng.random(burst.shape) < 0.01] = 0.0  # dropouts
    fused = fuse_depths(burst)
    err = fused.depth_m - truth
    assert np.std(err) == pytest.approx(sigma / np.sqrt(n), rel=0.1)
    assert np.median(fused.se_m) == pytest.approx(sigma / np.sqrt(n), rel=0.15)
    assert np.all(fused.count >= 5)


def test_outliers_within_the_tolerance_count_and_beyond_it_do_not():
    base = np.full((3, 1), 1.0, np.float32)
    near, far = base.copy(), base.copy()
    near[2] += 0.9 * FUSION_TOL_M
    far[2] += 1.1 * FUSION_TOL_M
    assert fuse_depths(near).count[0] == 3 and fuse_depths(far).count[0] == 2


@pytest.mark.parametrize(
    "depths, match",
    [
        (np.zeros(5, np.float32), "need an \\(N, ...\\) float array"),
        (np.zeros((3, 4), np.int32), "need an \\(N, ...\\) float array"),
    ],
)
def test_bad_bursts_fail_with_the_reason(depths, match):
    with pytest.raises(InputError, match=match):
        fuse_depths(depths)
    with pytest.raises(InputError, match="tol_m must be > 0"):
        fuse_depths(np.ones((2, 3)), tol_m=0.0)


def test_a_burst_is_one_camera_s_frames():
    k = Intrinsics(4, 3, 2.0, 2.0, 2.0, 1.5)
    z = np.zeros((3, 4), np.float32)
    a = Frame(z, np.zeros((3, 4, 3), np.float32), z.astype(np.uint8), k, 0.0)
    check_burst([a, a])
    other = dataclasses.replace(a, intrinsics=dataclasses.replace(k, fx=3.0))
    with pytest.raises(InputError, match="frame 2 of the burst"):
        check_burst([a, other])
    with pytest.raises(InputError, match="at least one frame"):
        check_burst([])


def test_scan_frames_defaults_to_one_and_is_checked(tmp_path: Path):
    assert PerceptionConfig().scan_frames == 1
    assert "scan_frames = 1" in to_toml(StationConfig())
    for bad in (0, PerceptionConfig.MAX_SCAN_FRAMES + 1):
        path = tmp_path / "station.toml"
        path.write_text(f"[perception]\nscan_frames = {bad}\n")
        with pytest.raises(ConfigError, match=r"scan_frames = .* must be 1 to 30") as err:
            load_station(path)
        assert "\n" not in str(err.value)
    path.write_text("[perception]\nscan_frames = 5\n")
    assert load_station(path).perception.scan_frames == 5
