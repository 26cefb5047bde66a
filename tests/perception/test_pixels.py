"""The pixels that can see the ROI box: chosen once per calibration, and nothing lost by it."""

from __future__ import annotations

import numpy as np
import pytest
from perception_scenes import GRID_X

from pinsa.config import PerceptionConfig
from pinsa.errors import InputError
from pinsa.perception.pixels import roi_box_pixels
from pinsa.perception.segment import segment_dough
from pinsa.station.lens import pixel_rays
from pinsa.testing.clouds import default_view, dome_heights, render_cloud, view_from
from pinsa.types import Intrinsics

CFG = PerceptionConfig()
_, PINHOLE = default_view()
KINECT = Intrinsics(
    640, 576, 504.6, 504.7, 332.8, 348.8,
    (0.548, -0.021, 0.0, 0.0, -0.0027, 0.890, 0.086, -0.0139),
)  # fmt: skip


WIDE = np.arange(-0.26, 0.2601, 0.002)  # a dough grid reaching past the ROI's sides


def _cloud(T, K, seed=0, center=(0.02, -0.01), grid=GRID_X):
    rng = np.random.default_rng(seed)
    h = dome_heights(grid, grid, center_xy_m=center, lumps=4, rng=rng)
    return render_cloud(h, grid, grid, T, K, rng)


def _same(a, b):
    return (
        np.array_equal(a.points_m, b.points_m)
        and a.plane == b.plane
        and a.n_roi_points == b.n_roi_points
        and a.viewpoint_m == b.viewpoint_m
    )


@pytest.mark.parametrize(
    "T, K",
    [
        (default_view()[0], PINHOLE),
        (default_view()[0], KINECT),  # through the distorted lens
        (view_from(30.0, 1.0), PINHOLE),  # a full-view table: the ROI is a small part
    ],
    ids=["station", "kinect-lens", "full-view-30deg"],
)
def test_segmenting_only_the_chosen_pixels_is_bit_for_bit_the_whole_frame(T, K):
    cloud = _cloud(T, K)
    view = roi_box_pixels(K, T, CFG.roi_m)
    whole = segment_dough(cloud, T, CFG, np.random.default_rng(3))
    mine = segment_dough(cloud, T, CFG, np.random.default_rng(3), pixels=view.index)
    assert _same(whole, mine)
    assert view.fraction < 0.3


def test_a_dough_across_the_roi_side_loses_nothing_either():
    T, K = default_view()
    cloud = _cloud(T, K, seed=1, center=(0.17, 0.0), grid=WIDE)
    view = roi_box_pixels(K, T, CFG.roi_m)
    whole = segment_dough(cloud, T, CFG, np.random.default_rng(0))
    assert whole.points_m[:, 0].max() > 0.21  # it does reach the ROI's side
    assert _same(whole, segment_dough(cloud, T, CFG, np.random.default_rng(0), view.index))


def test_a_pixel_left_out_cannot_see_the_box_at_any_depth():
    T = view_from(30.0, 1.0)
    view = roi_box_pixels(PINHOLE, T, CFG.roi_m, margin_m=0.0)
    rays = pixel_rays(PINHOLE).reshape(-1, 3).astype(np.float64)
    out = np.setdiff1d(np.arange(rays.shape[0]), view.index)
    depths = np.linspace(0.05, 4.0, 800)
    x0, x1, y0, y1, z0, z1 = CFG.roi_m
    for idx in (view.index, out):
        pick = idx[:: max(idx.size // 400, 1)]
        p = rays[pick][:, None, :] * depths[None, :, None]  # (pixels, depths, 3) camera frame
        b = p @ T[:3, :3].T + T[:3, 3]
        inside = (
            (b[..., 0] >= x0) & (b[..., 0] <= x1) & (b[..., 1] >= y0) & (b[..., 1] <= y1)
            & (b[..., 2] >= z0) & (b[..., 2] <= z1)
        )  # fmt: skip
        hits = inside.any(axis=1)
        if idx is out:
            assert not hits.any()
        else:  # a chosen pixel (no margin) sees the box at some depth; the sampling of depths
            assert hits.mean() > 0.97  # can step over a box corner seen edge-on
    np.testing.assert_array_equal(view.rays, pixel_rays(PINHOLE).reshape(-1, 3)[view.index])


def test_the_margin_grows_the_set_and_the_arrays_are_read_only():
    T, K = default_view()
    tight = roi_box_pixels(K, T, CFG.roi_m, margin_m=0.0)
    loose = roi_box_pixels(K, T, CFG.roi_m)
    assert np.isin(tight.index, loose.index).all() and loose.index.size > tight.index.size
    assert np.all(np.diff(loose.index) > 0)
    with pytest.raises(ValueError):
        loose.index[0] = 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"roi_m": (0.0, 1.0)}, "roi_m must be 6 finite"),
        ({"roi_m": (0, 1, 0, 1, 0, np.nan)}, "roi_m must be 6 finite"),
        ({"margin_m": -0.01}, "margin_m must be >= 0"),
        ({"T_board_camera": np.eye(3)}, "T_board_camera"),
    ],
)
def test_bad_arguments_fail_with_the_reason(kwargs, match):
    args = {"intrinsics": PINHOLE, "T_board_camera": default_view()[0], "roi_m": CFG.roi_m}
    with pytest.raises(InputError, match=match):
        roi_box_pixels(**(args | kwargs))


def test_segment_dough_refuses_pixels_that_are_not_indices_of_the_cloud():
    T, K = default_view()
    cloud = _cloud(T, K)
    with pytest.raises(InputError, match="pixels index points"):
        segment_dough(cloud, T, CFG, np.random.default_rng(0), pixels=np.array([0, 10**7]))
    with pytest.raises(InputError, match="1-D array of point indices"):
        segment_dough(cloud, T, CFG, np.random.default_rng(0), pixels=np.array([0.5, 1.0]))


def test_a_distorted_lens_renders_every_point_on_its_pixel_s_ray():
    T, _ = default_view()
    cloud = _cloud(T, KINECT).reshape(-1, 3).astype(np.float64)
    rays = pixel_rays(KINECT).reshape(-1, 3).astype(np.float64)
    ok = cloud[:, 2] > 0
    np.testing.assert_allclose(cloud[ok, :2] / cloud[ok, 2:], rays[ok, :2], atol=1e-5)
