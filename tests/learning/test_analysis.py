"""The paper's mask and area arithmetic on hand-made grids with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pinsa.errors import InputError
from pinsa.learning.analysis import effect_mask, pearson_fit, press_effect

MM = 1e-3


def test_each_condition_of_the_mask():
    Z_b = np.zeros((5, 5))
    Z_a = np.zeros((5, 5))
    # (0,0): a drop of 3 mm with dough before and after -> in C
    Z_b[0, 0], Z_a[0, 0] = 10 * MM, 7 * MM
    # (0,1): a drop of 1 mm only -> fails (a)
    Z_b[0, 1], Z_a[0, 1] = 10 * MM, 9 * MM
    # (0,2): dough pushed away: 4 mm before, 0.3 mm after -> fails (b)
    Z_b[0, 2], Z_a[0, 2] = 4 * MM, 0.3 * MM
    # (0,3): nothing before, dough after (a rise, and fails (c)) -> not in C
    Z_b[0, 3], Z_a[0, 3] = 0.0, 5 * MM
    # (0,4): a rise -> fails (a)
    Z_b[0, 4], Z_a[0, 4] = 5 * MM, 8 * MM
    # (1,0): Z_b = 0.4 mm below the material threshold, Z_a negative noise -> fails (b), (c)
    Z_b[1, 0], Z_a[1, 0] = 0.4 * MM, -2 * MM
    # (1,1): exactly 0.5 mm after, 2 mm drop -> in C (conditions are >= and <=)
    Z_b[1, 1], Z_a[1, 1] = 2.5 * MM, 0.5 * MM
    mask = effect_mask(Z_b, Z_a)
    expected = np.zeros((5, 5), bool)
    expected[0, 0] = expected[1, 1] = True
    np.testing.assert_array_equal(mask, expected)


def test_area_depth_and_z_init_known_answer():
    # 65 x 65 squares of 5 mm, a 40 mm dome-ish plateau of 30 mm, a 7 x 5 patch pressed by 6 mm
    Z_b = np.zeros((65, 65))
    Z_b[20:45, 20:45] = 30 * MM
    Z_b[32, 32] = 33 * MM  # the press point's square
    Z_a = Z_b.copy()
    Z_a[29:36, 30:35] -= 6 * MM  # 35 squares, each -6 mm
    Z_a[29, 30] -= 4 * MM  # one square 10 mm deeper: mean drop = (34*6 + 10) / 35
    Z_a[10, 10] = 5 * MM  # dough pushed onto the empty board: excluded by (c)
    Z_a[20, 20] = 0.0  # dough pushed off a square: excluded by (b)
    e = press_effect(Z_b, Z_a)
    assert e.n_squares == 35
    assert e.area_m2 == pytest.approx(35 * 25e-6, rel=1e-12)
    assert e.mean_drop_m == pytest.approx((34 * 6 + 10) / 35 * MM, rel=1e-12)
    assert e.z_init_m == pytest.approx(33 * MM)


def test_no_visible_effect_gives_zero_area_and_drop():
    Z = np.full((5, 5), 20 * MM)
    e = press_effect(Z, Z - 1 * MM)
    assert (e.n_squares, e.area_m2, e.mean_drop_m) == (0, 0.0, 0.0)


def test_cell_size_scales_area():
    Z_b = np.full((3, 3), 10 * MM)
    e = press_effect(Z_b, Z_b - 2 * MM, cell_m=0.01)
    assert e.area_m2 == pytest.approx(9e-4)


def test_bad_maps_are_input_errors():
    with pytest.raises(InputError, match="must be equal"):
        press_effect(np.zeros((5, 5)), np.zeros((5, 4)))
    with pytest.raises(InputError, match="odd side"):
        press_effect(np.zeros((4, 4)), np.zeros((4, 4)))


def test_pearson_fit_matches_numpy_and_handles_constants():
    rng = np.random.default_rng(0)
    x = rng.normal(size=200)
    y = 2.5 * x + rng.normal(size=200)
    f = pearson_fit(x, y)
    assert f.r == pytest.approx(np.corrcoef(x, y)[0, 1], rel=1e-12)
    slope, intercept = np.polyfit(x, y, 1)
    assert f.slope == pytest.approx(slope, rel=1e-10)
    assert f.intercept == pytest.approx(intercept, rel=1e-9, abs=1e-12)
    assert math.isnan(pearson_fit([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]).r)
    assert math.isnan(pearson_fit([1.0, 2.0, 3.0], [4.0, 4.0, 4.0]).r)
    assert math.isnan(pearson_fit([1.0, 2.0], [1.0, 2.0]).r)
