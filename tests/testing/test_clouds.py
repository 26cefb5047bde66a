"""The synthetic depth clouds the perception tests run on: geometry, noise and artefacts."""

import numpy as np
import pytest

from pinsa.errors import InputError
from pinsa.geometry import apply
from pinsa.testing.clouds import (
    Artifacts,
    board_plane_in,
    default_view,
    dome_heights,
    render_cloud,
    render_depth,
)

GRID_X = np.arange(-0.2, 0.2001, 0.002)
GRID_Y = GRID_X.copy()
NONE = Artifacts(0.0, 0.0, 0.0)


def board_points(cloud, T):
    flat = cloud.reshape(-1, 3)
    return apply(T, flat[flat[:, 2] > 0])


def test_shape_dtype_and_determinism():
    T, K = default_view()
    h = dome_heights(GRID_X, GRID_Y, lumps=3, rng=np.random.default_rng(0))
    a = render_cloud(h, GRID_X, GRID_Y, T, K, np.random.default_rng(1))
    b = render_cloud(h, GRID_X, GRID_Y, T, K, np.random.default_rng(1))
    assert a.shape == (576, 640, 3) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, render_cloud(h, GRID_X, GRID_Y, T, K, np.random.default_rng(2)))


def test_the_default_camera_looks_at_the_board_from_about_a_metre():
    T, K = default_view()
    assert (K.width, K.height, K.fx) == (640, 576, 504.0)
    np.testing.assert_allclose(T[:3, 3], [0.57, 0.0, 0.70])
    # The optical axis points down at the board centre region.
    axis = T[:3, 2]
    t = -T[2, 3] / axis[2]
    assert np.hypot(*(T[:2, 3] + t * axis[:2])) < 0.05


def test_noise_free_board_and_table_lie_on_their_planes():
    T, K = default_view()
    empty = np.zeros((GRID_Y.size, GRID_X.size))
    cloud = render_cloud(empty, GRID_X, GRID_Y, T, K, np.random.default_rng(0), 0.0, NONE, ())
    p = board_points(cloud, T)
    inside = (np.abs(p[:, 0]) < 0.2999) & (np.abs(p[:, 1]) < 0.2499)
    outside = (np.abs(p[:, 0]) > 0.3001) | (np.abs(p[:, 1]) > 0.2501)
    assert inside.sum() > 50_000 and outside.sum() > 50_000
    assert np.abs(p[inside, 2]).max() < 1e-5  # the top
    assert np.abs(p[outside, 2] + 0.02).max() < 1e-5  # the table
    edge = ~inside & ~outside  # the board's near edge faces the camera
    assert edge.sum() > 100 and np.all((p[edge, 2] > -0.02 - 1e-5) & (p[edge, 2] < 1e-5))


def test_noise_free_dough_points_lie_on_the_height_field():
    T, K = default_view()
    h = dome_heights(GRID_X, GRID_Y, center_xy_m=(0.03, 0.01), yaw_rad=0.3)
    cloud = render_cloud(h, GRID_X, GRID_Y, T, K, np.random.default_rng(0), 0.0, NONE, ())
    p = board_points(cloud, T)
    from scipy.interpolate import RegularGridInterpolator

    surface = RegularGridInterpolator((GRID_Y, GRID_X), h, bounds_error=False, fill_value=0.0)
    dough = p[p[:, 2] > 1e-4]
    assert len(dough) > 2000
    assert np.abs(dough[:, 2] - surface(dough[:, 1::-1])).max() < 5e-4
    assert dough[:, 2].max() == pytest.approx(h.max(), abs=1e-3)


def test_noise_grows_with_depth_and_artifacts_appear():
    T, K = default_view()
    empty = np.zeros((GRID_Y.size, GRID_X.size))
    clean = render_depth(empty, GRID_X, GRID_Y, T, K, clutter=())
    cloud = render_cloud(
        empty,
        GRID_X,
        GRID_Y,
        T,
        K,
        np.random.default_rng(0),
        0.0015,
        Artifacts(dropout=0.02, outliers=0.0, flying=0.0),
        (),
    )
    depth = cloud[..., 2]
    both = (depth > 0) & (clean > 0)
    resid = (depth - clean)[both] / clean[both]
    assert np.std(resid) == pytest.approx(0.0015, rel=0.05)  # sigma = noise_m * depth / 1 m
    assert np.mean((depth == 0) & (clean > 0)) == pytest.approx(0.02, abs=0.003)
    noisy = render_cloud(
        empty,
        GRID_X,
        GRID_Y,
        T,
        K,
        np.random.default_rng(0),
        0.0,
        Artifacts(dropout=0.0, outliers=0.01, flying=0.0),
        (),
    )
    moved = np.abs(noisy[..., 2] - clean) > 1e-6
    assert np.mean(moved) == pytest.approx(0.01, abs=0.002)
    assert np.all(noisy[..., 2][moved] < clean[moved])  # outliers float in front


def test_flying_pixels_sit_between_the_two_sides_of_an_edge():
    T, K = default_view()
    h = dome_heights(GRID_X, GRID_Y)
    clean = render_depth(h, GRID_X, GRID_Y, T, K, clutter=())
    fly = render_cloud(
        h, GRID_X, GRID_Y, T, K, np.random.default_rng(0), 0.0, Artifacts(0.0, 0.0, 1.0), ()
    )[..., 2]
    changed = np.abs(fly - clean) > 1e-6
    assert changed.sum() > 50
    lo = np.minimum.reduce([np.roll(clean, s, a) for a in (0, 1) for s in (-1, 0, 1)])
    hi = np.maximum.reduce([np.roll(clean, s, a) for a in (0, 1) for s in (-1, 0, 1)])
    assert np.all((fly[changed] >= lo[changed] - 1e-9) & (fly[changed] <= hi[changed] + 1e-9))


def test_board_plane_in_a_wrong_frame():
    T, _ = default_view()
    np.testing.assert_allclose(board_plane_in(T, T), [0, 0, 1, 0], atol=1e-12)
    shifted = T.copy()
    shifted[2, 3] += 0.01  # the estimate puts the camera 1 cm higher: the board is at z = +1 cm
    np.testing.assert_allclose(board_plane_in(shifted, T), [0, 0, 1, -0.01], atol=1e-12)


def test_bad_grids_are_input_errors():
    T, K = default_view()
    with pytest.raises(InputError, match="shape"):
        render_depth(np.zeros((3, 4)), GRID_X, GRID_Y, T, K)
    with pytest.raises(InputError, match="common step"):
        render_depth(np.zeros((3, 3)), [0, 1, 3], [0, 1, 2], T, K)
    with pytest.raises(InputError, match="rng"):
        dome_heights(GRID_X, GRID_Y, lumps=2)
