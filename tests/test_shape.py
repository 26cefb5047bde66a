"""The final shape (``pinsa.shape``) on analytic height maps: discs and ellipses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from pinsa.dough import Dough, DoughParams
from pinsa.errors import InputError
from pinsa.shape import FOOTPRINT_MIN_HEIGHT_M, shape_of, shape_of_cloud

CELL_M = 0.001
N = 400  # a 40 cm map of 1 mm cells


def _grid(cx=0.0, cy=0.0):
    c = (np.arange(N) + 0.5 - N / 2) * CELL_M
    x, y = np.meshgrid(c - cx, c - cy)
    return x, y


def ellipse_map(a_m, b_m, yaw_rad=0.0, height_m=0.02, centre=(0.0, 0.0)):
    """A flat slab over an ellipse of semi-axes (a, b), its long axis at ``yaw_rad``."""
    x, y = _grid(*centre)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    u, v = c * x + s * y, -s * x + c * y
    return np.where((u / a_m) ** 2 + (v / b_m) ** 2 <= 1.0, height_m, 0.0)


def test_a_disc_has_its_area_aspect_one_and_no_thickness_spread():
    r = 0.1
    s = shape_of(ellipse_map(r, r), CELL_M)
    assert s.footprint_area_m2 == pytest.approx(math.pi * r * r, rel=2e-3)
    assert s.aspect_ratio == pytest.approx(1.0, abs=2e-3)
    assert s.thickness_std_m == pytest.approx(0.0, abs=1e-12)
    assert s.iou is None  # no target, no IoU


def test_an_ellipse_has_its_area_and_its_axis_ratio_at_any_heading():
    for yaw in (0.0, 0.4, 1.2):
        s = shape_of(ellipse_map(0.12, 0.06, yaw, centre=(0.02, -0.03)), CELL_M)
        assert s.footprint_area_m2 == pytest.approx(math.pi * 0.12 * 0.06, rel=3e-3)
        assert s.aspect_ratio == pytest.approx(2.0, rel=5e-3)


def test_an_ellipse_has_iou_one_with_itself_wherever_and_however_it_lies():
    for yaw, centre in ((0.0, (0.0, 0.0)), (0.7, (0.03, 0.01)), (2.0, (-0.05, 0.04))):
        s = shape_of(ellipse_map(0.1, 0.06, yaw, centre=centre), CELL_M, (0.2, 0.12))
        assert s.iou == pytest.approx(1.0, abs=0.01)


def _circle_ellipse_intersection(r, a, b):
    """Area inside both a circle of radius r and a concentric ellipse (a, b): polar integral."""

    def rho2(t):
        return min(r * r, (a * b) ** 2 / ((b * math.cos(t)) ** 2 + (a * math.sin(t)) ** 2))

    return 4 * quad(lambda t: 0.5 * rho2(t), 0, math.pi / 2, limit=200)[0]


def test_a_disc_against_an_ellipse_gives_the_known_iou():
    # the disc inside the ellipse: IoU = disc / ellipse = 4 r^2 / (A B)
    s = shape_of(ellipse_map(0.05, 0.05), CELL_M, (0.2, 0.1))
    assert s.iou == pytest.approx(0.5, abs=0.005)
    # a disc of radius 0.08 against a 0.2 x 0.1 ellipse: they cross
    r, a, b = 0.08, 0.1, 0.05
    both = _circle_ellipse_intersection(r, a, b)
    known = both / (math.pi * r * r + math.pi * a * b - both)
    assert shape_of(ellipse_map(r, r), CELL_M, (2 * a, 2 * b)).iou == pytest.approx(
        known, abs=0.005
    )


def test_a_target_past_the_map_still_counts_its_whole_area():
    # a 10 cm disc on a 10.4 cm map against a 30 x 20 cm target, most of it off the map
    h = ellipse_map(0.05, 0.05)[150:254, 150:254]
    s = shape_of(h, CELL_M, (0.3, 0.2))
    assert s.iou == pytest.approx(0.05**2 / (0.15 * 0.1), abs=0.005)


def test_thickness_spread_is_the_std_over_the_footprint():
    h = ellipse_map(0.1, 0.1, height_m=0.02)
    x, _ = _grid()
    h = np.where(h > 0, np.where(x < 0, 0.01, 0.03), 0.0)  # half 1 cm, half 3 cm thick
    assert shape_of(h, CELL_M).thickness_std_m == pytest.approx(0.01, rel=1e-2)


def test_the_footprint_is_above_the_stated_height_only():
    h = ellipse_map(0.1, 0.1, height_m=FOOTPRINT_MIN_HEIGHT_M)  # exactly at it: not dough
    assert shape_of(h, CELL_M).footprint_area_m2 == 0.0
    assert shape_of(h + 1e-6, CELL_M).footprint_area_m2 > 0.0
    empty = shape_of(np.zeros((10, 10)), CELL_M, (0.2, 0.1))
    assert empty.footprint_area_m2 == 0.0 and empty.iou == 0.0 and math.isnan(empty.aspect_ratio)


def test_a_cloud_is_rasterised_as_the_twins_see_it():
    params = DoughParams()
    dough = Dough(np.zeros(params.grid_shape()), params)
    X, Y = np.meshgrid(dough.x_m, dough.y_m)
    inside = (X / 0.1) ** 2 + (Y / 0.06) ** 2 <= 1.0
    points = np.column_stack([X[inside], Y[inside], np.full(inside.sum(), 0.02)])
    s = shape_of_cloud(points, params, (0.2, 0.12))
    assert s.footprint_area_m2 == pytest.approx(math.pi * 0.1 * 0.06, rel=0.02)
    assert s.aspect_ratio == pytest.approx(0.1 / 0.06, rel=0.02)
    assert s.iou == pytest.approx(1.0, abs=0.03)


@pytest.mark.parametrize(
    ("target", "needle"),
    [((0.1, 0.2), "a >= b"), ((0.2, 0.0), "positive"), ((0.2,), "two lengths")],
)
def test_a_bad_target_is_refused(target, needle):
    with pytest.raises(InputError, match=needle):
        shape_of(np.zeros((4, 4)), CELL_M, target)


def test_a_bad_map_is_refused():
    with pytest.raises(InputError, match="2-D"):
        shape_of(np.zeros(4), CELL_M)
    with pytest.raises(InputError, match="cell_m"):
        shape_of(np.zeros((4, 4)), 0.0)
