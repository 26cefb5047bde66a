import dataclasses

import numpy as np
import pytest
from perception_scenes import GRID_X, GRID_Y, scene

from pinsa.config import PerceptionConfig
from pinsa.errors import ConfigError, InputError, PerceptionError
from pinsa.geometry import apply, invert
from pinsa.perception.measure import robust_height
from pinsa.perception.segment import segment_dough
from pinsa.testing.clouds import Artifacts, default_view, render_cloud

CFG = PerceptionConfig()


def seg(cloud, T, seed=0, cfg=CFG):
    return segment_dough(cloud, T, cfg, np.random.default_rng(seed))


def plane_errors(cloud, truth):
    n = np.array(cloud.plane.normal)
    angle_deg = np.degrees(np.arccos(np.clip(n @ truth[:3], -1.0, 1.0)))
    return angle_deg, abs(cloud.plane.offset_m - truth[3])


def test_organised_and_flat_clouds_give_the_same_dough():
    s = scene()
    a = seg(s.cloud, s.T_true)
    b = seg(s.cloud.reshape(-1, 3), s.T_true)
    np.testing.assert_array_equal(a.points_m, b.points_m)
    assert a.n_roi_points == b.n_roi_points
    c = seg(s.cloud.astype(np.float64), s.T_true)
    assert abs(c.points_m.shape[0] - a.points_m.shape[0]) <= 0.01 * a.points_m.shape[0]


def test_same_seed_same_result_bit_for_bit():
    s = scene()
    a, b = seg(s.cloud, s.T_true, seed=3), seg(s.cloud, s.T_true, seed=3)
    np.testing.assert_array_equal(a.points_m, b.points_m)
    assert a.plane == b.plane
    other = seg(s.cloud, s.T_true, seed=4)
    assert abs(other.plane.offset_m - a.plane.offset_m) < 2e-4


def test_plane_matches_the_true_board_despite_calibration_error():
    s = scene(wrong_extrinsics=True)
    cloud = seg(s.cloud, s.T_used)
    angle_deg, offset_m = plane_errors(cloud, s.plane)
    # The given frame is tilted by ~0.5° and offset by 4 mm; the fit must see the real board.
    assert np.degrees(np.arccos(s.plane[2])) > 0.4 and abs(s.plane[3]) > 0.003
    assert angle_deg < 0.05
    assert offset_m < 3e-4
    # Heights are measured from the fitted plane: the same cloud gives the same height with
    # the right extrinsics and the wrong ones (which put the board 4 mm off).
    right = seg(scene().cloud, scene().T_true)
    assert abs(robust_height(cloud.points_m)[0] - robust_height(right.points_m)[0]) < 3e-4
    assert abs(robust_height(cloud.points_m)[0] - s.peak_m) < 2.5e-3


def test_heights_are_distances_above_the_plane_and_xy_stay_in_the_board_frame():
    s = scene(artifacts=Artifacts(0, 0, 0), noise_m=0.0, lumps=0)
    cloud = seg(s.cloud, s.T_true)
    # Noise-free: every point lies on the dough surface, so its z is the dome height at its xy.
    from scipy.interpolate import RegularGridInterpolator

    h = RegularGridInterpolator((GRID_Y, GRID_X), s.heights)(cloud.points_m[:, 1::-1])
    assert np.max(np.abs(cloud.points_m[:, 2] - h)) < 5e-4
    assert cloud.points_m.dtype == np.float64
    assert cloud.viewpoint_m is not None
    np.testing.assert_allclose(cloud.viewpoint_m, s.T_true[:3, 3], atol=1e-4)


def test_rim_points_inside_the_inlier_band_are_kept():
    # With a wide RANSAC band, points 3-6 mm up are plane inliers; they are still dough.
    s = scene()
    cfg = dataclasses.replace(CFG, ransac_inlier_m=0.006, above_plane_m=0.003)
    cloud = seg(s.cloud, s.T_true, cfg=cfg)
    z = cloud.points_m[:, 2]
    rim = (z > 0.003) & (z < 0.006)
    assert rim.sum() > 0.02 * z.size
    assert z.min() > 0.003


def test_invalid_points_are_dropped():
    s = scene()
    dirty = s.cloud.copy()
    rng = np.random.default_rng(1)
    dirty[rng.random(dirty.shape[:2]) < 0.05] = np.nan
    dirty[rng.random(dirty.shape[:2]) < 0.05] = 0.0
    dirty[0, 0] = [np.nan, 1.0, 1.0]  # partial NaNs, infinities
    dirty[0, 1] = [0.1, 0.1, np.inf]
    dirty[0, 2] = [np.inf, 0.0, 1.0]
    cloud = seg(dirty, s.T_true)
    assert np.all(np.isfinite(cloud.points_m))
    clean = seg(s.cloud, s.T_true)
    assert abs(cloud.points_m.shape[0] / clean.points_m.shape[0] - 0.9) < 0.03


def test_dough_points_come_from_the_roi_only():
    s = scene()
    cloud = seg(s.cloud, s.T_true)
    x0, x1, y0, y1, _, _ = CFG.roi_m
    p = cloud.points_m
    assert np.all((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1))
    # The clutter (robot base, bowl, scraper) is outside the ROI; only the dough is left, and
    # the outliers floating in front of it are gone.
    assert p[:, 2].max() < s.peak_m + 0.01
    assert np.hypot(*(p[:, :2].mean(axis=0) - [0.02, -0.01])) < 0.04


def test_flat_dough_covering_the_roi_does_not_pass_for_the_board():
    # A pancake whose flat top offers more points than the visible board: the board is still the
    # plane with nothing below it.
    s = scene(peak_m=0.02, semi_axes_m=(0.16, 0.15), center_xy_m=(0.0, 0.0), exponent=0.05, lumps=0)
    cfg = dataclasses.replace(CFG, roi_m=(-0.17, 0.17, -0.17, 0.17, -0.03, 0.15))
    cloud = seg(s.cloud, s.T_true, cfg=cfg)
    assert abs(cloud.plane.offset_m) < 5e-4
    assert np.median(cloud.points_m[:, 2]) > 0.015


def test_specks_above_the_board_are_not_dough():
    T, K = default_view()
    empty = np.zeros((GRID_Y.size, GRID_X.size))
    cloud = render_cloud(empty, GRID_X, GRID_Y, T, K, np.random.default_rng(0), noise_m=0.002)
    # Noise alone pushes board points above 3 mm here, but no blob is dough-sized.
    board = apply(T, cloud.reshape(-1, 3)[cloud.reshape(-1, 3)[:, 2] > 0])
    assert np.count_nonzero(board[:, 2] > 0.003) > 100
    with pytest.raises(PerceptionError, match="no dough"):
        seg(cloud, T)


def test_board_without_dough_raises():
    T, K = default_view()
    empty = np.zeros((GRID_Y.size, GRID_X.size))
    cloud = render_cloud(empty, GRID_X, GRID_Y, T, K, np.random.default_rng(0), noise_m=0.0)
    with pytest.raises(PerceptionError, match="no dough") as info:
        seg(cloud, T)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("points", "match"),
    [
        (np.zeros((10, 3), dtype=np.int32), "dtype"),
        (np.zeros((10, 2)), "shape"),
        (np.zeros(30), "shape"),
        (np.zeros((4, 5, 4)), "shape"),
        (np.zeros((2, 3, 4, 3)), "shape"),
        ([[0.0, 0.0, 1.0]] * 10, "numpy array"),
    ],
)
def test_bad_arrays_are_input_errors(points, match):
    with pytest.raises(InputError, match=match):
        segment_dough(points, np.eye(4), CFG, np.random.default_rng(0))


def test_bad_settings_are_config_errors():
    with pytest.raises(ConfigError, match="roi_m"):
        seg(scene().cloud, scene().T_true, cfg=dataclasses.replace(CFG, roi_m=(1, 0, 0, 1, 0, 1)))
    with pytest.raises(ConfigError, match="ransac_sample"):
        seg(scene().cloud, scene().T_true, cfg=dataclasses.replace(CFG, ransac_sample=0))


def test_bad_transform_is_an_input_error():
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(InputError, match="NaN"):
        seg(scene().cloud, T)


def test_all_invalid_points_raise():
    with pytest.raises(PerceptionError, match="no valid points"):
        seg(np.zeros((576, 640, 3), np.float32), np.eye(4))
    with pytest.raises(PerceptionError, match="no valid points"):
        seg(np.full((100, 3), np.nan), np.eye(4))


def test_roi_away_from_the_cloud_raises():
    s = scene()
    cfg = dataclasses.replace(CFG, roi_m=(2.0, 2.5, 2.0, 2.5, -0.03, 0.15))
    with pytest.raises(PerceptionError, match="in the ROI") as info:
        seg(s.cloud, s.T_true, cfg=cfg)
    assert "\n" not in str(info.value)


def test_no_plane_in_a_cloud_of_scattered_points():
    rng = np.random.default_rng(0)
    board = np.column_stack(
        [
            rng.uniform(-0.2, 0.2, 20000),
            rng.uniform(-0.2, 0.2, 20000),
            rng.uniform(-0.03, 0.15, 20000),
        ]
    )
    T, _ = default_view()
    cam = apply(invert(T), board).astype(np.float32)
    with pytest.raises(PerceptionError, match="no board plane"):
        seg(cam, T)


def test_wrong_extrinsics_put_the_board_out_of_reach():
    # Extrinsics rotated by 90° about x: the board becomes a wall, which no hypothesis may be.
    s = scene()
    R = np.eye(4)
    R[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    with pytest.raises(PerceptionError):
        seg(s.cloud, R @ s.T_true)
