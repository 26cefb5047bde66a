import numpy as np
import pytest
from perception_scenes import scene

from pinsa.config import PerceptionConfig
from pinsa.errors import InputError, PerceptionError
from pinsa.perception.heightmap import (
    PREDICTOR_GRID,
    PRESS_GRID,
    cell_centers,
    height_map,
    predictor_height_map,
    press_height_map,
)
from pinsa.perception.measure import measure
from pinsa.perception.segment import segment_dough


def patch(x0, x1, y0, y1, z, step=0.001):
    """A dense square grid of points at height z (a function of x, y allowed)."""
    xs = np.arange(x0 + step / 2, x1, step)
    ys = np.arange(y0 + step / 2, y1, step)
    X, Y = np.meshgrid(xs, ys)
    Z = z(X, Y) if callable(z) else np.full(X.shape, z)
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


@pytest.mark.parametrize("method", ["bin", "delaunay"])
def test_rows_are_y_and_columns_are_x(method):
    # A 1 cm plateau in the cell one step up in +x and two steps up in +y from the centre.
    pts = patch(0.005, 0.015, 0.015, 0.025, 0.02)
    m = height_map(pts, (0.0, 0.0), n_cells=5, cell_m=0.01, method=method)
    assert m.shape == (5, 5)
    row, col = np.unravel_index(np.argmax(m), m.shape)
    assert (row, col) == (4, 3)
    assert m[4, 3] == pytest.approx(0.02, abs=1e-9)
    assert m[2, 2] == 0.0


def test_cell_centres_put_the_centre_cell_on_the_centre():
    x, y = cell_centers((0.1, -0.2), 65, 0.005)
    assert x[32] == pytest.approx(0.1) and y[32] == pytest.approx(-0.2)
    assert x[1] - x[0] == pytest.approx(0.005) and x[-1] == pytest.approx(0.1 + 0.16)


@pytest.mark.parametrize("method", ["bin", "delaunay"])
def test_a_linear_surface_is_reproduced_cell_by_cell(method):
    # z = 2 cm + 0.1 x - 0.05 y: the mean of a cell equals the value at its centre, both ways.
    def surface(X, Y):
        return 0.02 + 0.1 * X - 0.05 * Y

    pts = patch(-0.06, 0.06, -0.06, 0.06, surface, step=0.00125)
    m = height_map(pts, (0.0, 0.0), n_cells=9, cell_m=0.01, method=method)
    x, y = cell_centers((0.0, 0.0), 9, 0.01)
    X, Y = np.meshgrid(x, y)
    np.testing.assert_allclose(m, surface(X, Y), atol=1e-6)


def test_bin_fills_holes_inside_the_footprint_only():
    # Cells 2..8 of an 11-cell map (1 cm) hold points, except a 2x2 hole and a notch in the edge.
    pts = patch(-0.035, 0.035, -0.035, 0.035, 0.01)
    x, y = pts[:, 0], pts[:, 1]
    hole = (x >= -0.005) & (x < 0.015) & (y >= -0.005) & (y < 0.015)
    notch = (x >= -0.005) & (x < 0.005) & (y < -0.025)
    m = height_map(pts[~hole & ~notch], (0.0, 0.0), n_cells=11, cell_m=0.01)
    assert np.count_nonzero(m) == 49  # the hole and the notch are filled...
    assert np.all(m[2:9, 2:9] == pytest.approx(0.01))
    assert not m[:2].any() and not m[:, 9:].any()  # ...and nothing else


def test_presets_have_the_papers_sizes():
    pts = patch(-0.05, 0.05, -0.05, 0.05, 0.01)
    assert press_height_map(pts, (0.0, 0.0)).shape == (65, 65)
    assert predictor_height_map(pts, (0.0, 0.0)).shape == (35, 35)
    assert PRESS_GRID.side_m == pytest.approx(0.325) and PREDICTOR_GRID.side_m == pytest.approx(
        0.35
    )


@pytest.fixture(scope="module")
def dough():
    s = scene()
    cloud = segment_dough(s.cloud, s.T_true, PerceptionConfig(), np.random.default_rng(0))
    return cloud, measure(cloud)


@pytest.mark.parametrize(("grid", "center"), [(PREDICTOR_GRID, "centroid"), (PRESS_GRID, "top")])
def test_bin_and_delaunay_agree_on_a_rendered_cloud(dough, grid, center):
    cloud, state = dough
    c = state.centroid_xy_m if center == "centroid" else state.highest_xy_m
    fast = height_map(cloud.points_m, c, grid.n_cells, grid.cell_m, method="bin")
    slow = height_map(cloud.points_m, c, grid.n_cells, grid.cell_m, method="delaunay")
    both = (fast > 0) & (slow > 0)
    either = (fast > 0) | (slow > 0)
    # Same footprint up to its rim (Delaunay bridges the convex hull's bays)...
    assert both.sum() / either.sum() > 0.9
    # ...and the same heights within the camera noise.
    diff = np.abs(fast - slow)[both]
    assert np.median(diff) < 1e-3
    assert np.quantile(diff, 0.9) < 3e-3
    assert fast.max() == pytest.approx(slow.max(), abs=3e-3)


def test_empty_cloud_gives_an_empty_map():
    for method in ("bin", "delaunay"):
        m = height_map(np.zeros((0, 3)), (0.0, 0.0), 7, 0.01, method=method)
        assert m.shape == (7, 7) and not m.any()


def test_delaunay_on_collinear_points_is_a_perception_error():
    pts = np.column_stack([np.linspace(0, 0.01, 10), np.zeros(10), np.full(10, 0.01)])
    with pytest.raises(PerceptionError, match="triangulate"):
        height_map(pts, (0.0, 0.0), 5, 0.01, method="delaunay")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "cubic"}, "unknown method 'cubic'; known: bin, delaunay"),
        ({"n_cells": 0}, "n_cells"),
        ({"n_cells": 2.5}, "n_cells"),
        ({"cell_m": -0.01}, "cell_m"),
        ({"cell_m": float("nan")}, "cell_m"),
        ({"points_m": np.zeros((4, 2))}, r"\(N, 3\)"),
        ({"center_xy_m": (0.0, np.nan)}, "center_xy_m"),
        ({"center_xy_m": (0.0, 0.0, 0.0)}, "center_xy_m"),
    ],
)
def test_bad_arguments_are_input_errors(kwargs, match):
    args = {"points_m": np.zeros((4, 3)), "center_xy_m": (0.0, 0.0), "n_cells": 5, "cell_m": 0.01}
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        height_map(**args)
