import numpy as np
import pytest
from perception_scenes import GRID_X, GRID_Y, axis_error_deg, scene

from pinsa.config import PerceptionConfig
from pinsa.errors import InputError, PerceptionError
from pinsa.geometry import apply
from pinsa.perception.measure import (
    HEIGHT_CELL_M,
    footprint,
    measure,
    principal_axis,
    robust_height,
)
from pinsa.perception.segment import segment_dough
from pinsa.testing.clouds import default_view, render_cloud
from pinsa.types import DoughCloud, Plane

FLAT = Plane((0.0, 0.0, 1.0), 0.0)


def cloud_of(points, viewpoint=None):
    return DoughCloud(np.asarray(points, dtype=float), FLAT, len(points), viewpoint)


def segmented(**kw):
    s = scene(**kw)
    return s, segment_dough(s.cloud, s.T_true, PerceptionConfig(), np.random.default_rng(0))


def ellipse_cloud(rng, n, center=(0.01, -0.02), axes=(0.08, 0.05), yaw_deg=30.0, dense_side=None):
    """Points uniform in an ellipse (height 2 cm); ``dense_side`` keeps only 1 in 10 elsewhere."""
    u = rng.uniform(-1, 1, (n, 2))
    u = u[np.hypot(u[:, 0], u[:, 1]) <= 1]
    if dense_side is not None:
        sparse = (u @ np.asarray(dense_side)) < 0
        u = u[~sparse | (rng.random(len(u)) < 0.1)]
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    local = u * axes
    xy = local @ np.array([[c, s], [-s, c]]) + center
    return np.column_stack([xy, np.full(len(xy), 0.02)])


def test_height_ignores_isolated_outliers():
    _, dough = segmented()
    clean = measure(dough)
    rng = np.random.default_rng(5)
    pts = dough.points_m
    # One stray point 1-4 cm above the dough in each of 60 cells (the highest ones among them),
    # and a few lone points far away from it.
    _, first = np.unique(np.floor(pts[:, :2] / HEIGHT_CELL_M), axis=0, return_index=True)
    top_first = first[np.argsort(pts[first, 2])[-60:]]
    floaters = pts[top_first] + np.column_stack([np.zeros((60, 2)), rng.uniform(0.01, 0.04, 60)])
    strays = np.column_stack([rng.uniform(-0.2, 0.2, (5, 2)), rng.uniform(0.06, 0.12, 5)])
    noisy = np.vstack([pts, floaters, strays])
    assert noisy[:, 2].max() > clean.height_m + 0.02  # the plain max would be far off
    got = measure(cloud_of(noisy, dough.viewpoint_m))
    assert abs(got.height_m - clean.height_m) < 1e-3
    assert np.hypot(*np.subtract(got.centroid_xy_m, clean.centroid_xy_m)) < 2e-3


def test_segmentation_drops_points_floating_in_front_of_the_dough():
    s, dough = segmented()
    cloud = np.array(s.cloud)
    # Pull 300 dough pixels 2-10 cm toward the camera along their rays: multipath / outliers.
    z_board = apply(s.T_true, cloud.reshape(-1, 3))[:, 2]
    on_dough = np.flatnonzero((z_board > 0.01) & (cloud.reshape(-1, 3)[:, 2] > 0))
    rng = np.random.default_rng(2)
    pick = rng.choice(on_dough, 300, replace=False)
    flat = cloud.reshape(-1, 3)
    depth = flat[pick, 2:3]
    flat[pick] *= (depth - rng.uniform(0.02, 0.10, (300, 1))) / depth
    dirty = segment_dough(cloud, s.T_true, PerceptionConfig(), np.random.default_rng(0))
    assert dirty.points_m[:, 2].max() < s.peak_m + 0.01
    assert abs(measure(dirty).height_m - measure(dough).height_m) < 1e-3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_height_and_highest_point_match_the_truth(seed):
    s, dough = segmented(seed=seed, lumps=0, center_xy_m=(-0.03 + 0.03 * seed, 0.02))
    state = measure(dough)
    assert abs(state.height_m - s.peak_m) < 2.5e-3
    iy, ix = np.unravel_index(np.argmax(s.heights), s.heights.shape)
    # A dome's top is flat: anywhere within a centimetre of the apex is "the highest point".
    assert np.hypot(state.highest_xy_m[0] - GRID_X[ix], state.highest_xy_m[1] - GRID_Y[iy]) < 0.012
    assert state.n_points == len(dough.points_m)
    assert state.cloud is dough


def test_footprint_centroid_and_axis_are_not_biased_by_point_density():
    rng = np.random.default_rng(0)
    # 10x denser on one side of the minor axis (along +spine), then across it.
    spine = [np.cos(np.radians(30)), np.sin(np.radians(30))]
    for side, raw_axis_off_deg in ((spine, 10.0), ([0.0, 1.0], 0.0)):
        pts = ellipse_cloud(rng, 120_000, dense_side=side)
        truth_c, truth_a = (0.01, -0.02), tuple(spine)
        raw_c, raw_a = principal_axis(pts[:, :2])
        state = measure(cloud_of(pts))
        # The test bites: raw points put the centroid 1-2 cm off and (first case) turn the axis.
        assert np.hypot(raw_c[0] - truth_c[0], raw_c[1] - truth_c[1]) > 0.01
        assert axis_error_deg(raw_a, truth_a) >= raw_axis_off_deg
        assert np.hypot(*np.subtract(state.centroid_xy_m, truth_c)) < 1.5e-3
        assert axis_error_deg(state.axis_xy, truth_a) < 1.5
        assert np.hypot(*state.axis_xy) == pytest.approx(1.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_footprint_hidden_by_an_oblique_view_is_completed(seed):
    rng = np.random.default_rng(100 + seed)
    kw = {
        "seed": seed,
        "center_xy_m": tuple(rng.uniform(-0.05, 0.05, 2)),
        "yaw_rad": float(rng.uniform(0, np.pi)),
        "semi_axes_m": (float(rng.uniform(0.075, 0.095)), float(rng.uniform(0.045, 0.06))),
    }
    s, dough = segmented(**kw)
    truth_c, truth_a = s.truth_footprint()
    state = measure(dough)
    assert np.hypot(*np.subtract(state.centroid_xy_m, truth_c)) < 4e-3
    assert axis_error_deg(state.axis_xy, truth_a) < 4.0
    # Without the viewpoint the far slope's foot is simply missing: the centroid drifts to the
    # camera side (+x here), so the completion is doing the work.
    blind = measure(DoughCloud(dough.points_m, dough.plane, dough.n_roi_points))
    assert blind.centroid_xy_m[0] - truth_c[0] > 3e-3
    raw_c, _ = principal_axis(dough.points_m[:, :2])
    assert raw_c[0] - truth_c[0] > 0.01


@pytest.mark.parametrize("seed", [0, 1])
def test_physics_doughs_before_and_after_pressing(seed):
    dough_mod = pytest.importorskip("pinsa.dough.heightfield")
    rng = np.random.default_rng(seed)
    dough = dough_mod.Dough.random(dough_mod.DoughParams(), rng)
    T, K = default_view()
    for n_presses in (0, 10):
        for _ in range(n_presses):
            xy = dough.highest_xy_m()
            dough.press(xy, dough_mod.press_yaw_rad(dough, xy))
        cam = render_cloud(dough.h_m, dough.x_m, dough.y_m, T, K, rng)
        state = measure(segment_dough(cam, T, PerceptionConfig(), rng))
        X, Y = np.meshgrid(dough.x_m, dough.y_m)
        on = dough.h_m > 0.003
        truth_c, truth_a = principal_axis(np.column_stack([X[on], Y[on]]))
        assert abs(state.height_m - dough.height_m()) < 4e-3
        assert np.hypot(*np.subtract(state.centroid_xy_m, truth_c)) < 5e-3
        assert axis_error_deg(state.axis_xy, truth_a) < 8.0


def test_footprint_counts_each_cell_once():
    g = np.arange(0.0005, 0.02, 0.001)
    X, Y = np.meshgrid(g, g)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, 0.01)])
    pts = np.vstack([pts, np.repeat(pts[:1], 500, axis=0)])  # a pile on one cell changes nothing
    cells = footprint(pts, cell_m=0.004)
    assert len(cells) == 25
    np.testing.assert_allclose(cells.mean(axis=0), [0.01, 0.01])


def test_axis_sign_is_fixed():
    for yaw_deg, want in ((30.0, (0.866, 0.5)), (150.0, (0.866, -0.5)), (80.0, (0.174, 0.985))):
        pts = ellipse_cloud(np.random.default_rng(1), 40_000, yaw_deg=yaw_deg)
        state = measure(cloud_of(pts))
        assert state.axis_xy == pytest.approx(want, abs=0.02)
        assert -90.0 < np.degrees(state.yaw_rad) <= 90.0
    # Exactly along y (a symmetric grid): the tie goes to +y.
    g = np.arange(-0.02, 0.0201, 0.001)
    X, Y = np.meshgrid(g / 2, g * 2)
    grid = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, 0.01)])
    assert principal_axis(grid[:, :2])[1] == (0.0, 1.0)


def test_tiny_cloud_still_gets_a_height():
    h, xy = robust_height(np.array([[0.0, 0.0, 0.01], [0.1, 0.1, 0.02]]))
    assert h == 0.02 and xy == (0.1, 0.1)


def test_empty_or_malformed_clouds_raise():
    with pytest.raises(PerceptionError, match="empty"):
        measure(cloud_of(np.zeros((0, 3))))
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        measure(DoughCloud(np.zeros((5, 2)), FLAT, 5))
