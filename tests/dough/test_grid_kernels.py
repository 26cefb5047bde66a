"""bin_heights' compiled loops give bin_heights_reference's maps bit for bit; the grid kernels
give what the scipy.ndimage calls they stand for give, ties of the nearest-cell search included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from pinsa.config import StationConfig
from pinsa.dough import Dough, grid_kernels
from pinsa.dough.grid import bin_heights, bin_heights_reference, reference_kernels
from pinsa.sim.model import field_cloud

CFG = StationConfig()


def assert_same_map(pts, centre, n, cell_m):
    fast = bin_heights(pts, centre, n, cell_m)
    ref = bin_heights_reference(pts, centre, n, cell_m)
    assert fast.dtype == ref.dtype and fast.shape == ref.shape
    assert fast.tobytes() == ref.tobytes()


def random_masks(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        ny, nx = rng.integers(1, 30, 2)
        m = rng.random((ny, nx)) < rng.uniform(0.02, 0.6)
        yield m


def test_nearest_occupied_is_scipys_feature_transform_tie_for_tie():
    for m in random_masks(400):
        if not m.any():
            continue
        _, (ri, ci) = ndimage.distance_transform_edt(~m, return_indices=True)
        r2, c2 = grid_kernels.nearest_occupied(m)
        assert np.array_equal(ri, r2) and np.array_equal(ci, c2)


def test_a_symmetric_mask_is_all_ties():
    m = np.zeros((21, 21), dtype=bool)
    m[[0, 0, 20, 20, 10], [0, 20, 0, 20, 10]] = True
    m[5, 5] = m[15, 15] = m[5, 15] = m[15, 5] = True
    _, (ri, ci) = ndimage.distance_transform_edt(~m, return_indices=True)
    r2, c2 = grid_kernels.nearest_occupied(m)
    assert np.array_equal(ri, r2) and np.array_equal(ci, c2)


def test_closing_and_hole_filling_are_scipys():
    square = np.ones((3, 3), dtype=bool)
    for m in random_masks(400, seed=1):
        closed = ndimage.binary_closing(m, structure=square)
        assert np.array_equal(grid_kernels.erode3(grid_kernels.dilate3(m)), closed)
        assert np.array_equal(grid_kernels.fill_holes(m), ndimage.binary_fill_holes(m))
        assert np.array_equal(grid_kernels.dilate3(m), ndimage.binary_dilation(m, square))
        assert np.array_equal(grid_kernels.erode3(m), ndimage.binary_erosion(m, square))


@pytest.mark.parametrize("seed", range(4))
def test_maps_of_model_fields(seed):
    dough = Dough.random(CFG.dough, np.random.default_rng(seed), CFG.hand)
    pts = field_cloud(dough, CFG.perception.above_plane_m).points_m
    assert_same_map(pts, (0.0, 0.0), 64, 0.38 / 64)  # the model env's map
    assert_same_map(pts, (0.01, -0.02), 65, 0.005)  # PRESS_GRID
    assert_same_map(pts, (0.0, 0.0), 35, 0.01)  # PREDICTOR_GRID
    assert_same_map(pts, (0.0, 0.0), 200, 0.002)  # Dough.from_cloud's


def test_sparse_clouds_leave_holes_to_fill():
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.normal(0.0, 0.03, (400, 2)), rng.uniform(0.0, 0.05, 400)])
    for n, cell_m in ((64, 0.005), (31, 0.003), (7, 0.02)):
        assert_same_map(pts, (0.002, -0.001), n, cell_m)


def test_edge_cases():
    one = np.array([[0.0, 0.0, 0.02]])
    assert_same_map(one, (0.0, 0.0), 1, 0.01)
    assert_same_map(one, (0.0, 0.0), 3, 0.01)
    assert_same_map(one, (1.0, 1.0), 5, 0.01)  # outside the map
    assert_same_map(np.zeros((0, 3)), (0.0, 0.0), 4, 0.01)
    edges = np.array(
        [[x, y, 0.01 * (1 + (x > 0))] for x in (-0.02, 0.0, 0.01) for y in (-0.01, 0.0)]
    )
    assert_same_map(edges, (0.0, 0.0), 4, 0.01)  # points on the cells' edges
    holes = np.array([[0.0, 0.0, 0.01], [0.04, 0.0, 0.02], [0.0, 0.04, 0.03], [0.04, 0.04, 0.04]])
    assert_same_map(holes, (0.02, 0.02), 5, 0.01)  # a ring of empty cells between them
    bad = np.array([[np.nan, 0.0, 0.01], [0.0, np.inf, 0.02], [0.0, 0.0, np.nan], [0.0, 0.0, 0.01]])
    fast, ref = (
        bin_heights(bad, (0.0, 0.0), 3, 0.01),
        bin_heights_reference(bad, (0.0, 0.0), 3, 0.01),
    )
    assert np.array_equal(fast, ref, equal_nan=True)
    f32 = np.array([[0.001, 0.0, 0.02], [0.0031, 0.0, 0.01]], dtype=np.float32)
    assert bin_heights(f32, (0.0, 0.0), 3, 0.01).tobytes() == (
        bin_heights_reference(f32, (0.0, 0.0), 3, 0.01).tobytes()
    )


def test_reference_kernels_switches_bin_heights(monkeypatch):
    def compiled(*args):
        raise AssertionError("the compiled path ran")

    monkeypatch.setattr(grid_kernels, "bin_heights", compiled)
    pts = np.array([[0.0, 0.0, 0.02]])
    with reference_kernels():
        bin_heights(pts, (0.0, 0.0), 3, 0.01)
        with reference_kernels(False), pytest.raises(AssertionError, match="compiled"):
            bin_heights(pts, (0.0, 0.0), 3, 0.01)
    with pytest.raises(AssertionError, match="compiled"):
        bin_heights(pts, (0.0, 0.0), 3, 0.01)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(-10, 10).map(lambda k: k * 0.005),
            st.integers(-10, 10).map(lambda k: k * 0.005),
            st.sampled_from([0.0, 0.01, 0.02, 0.03]),
        ),
        min_size=1,
        max_size=50,
    ),
    st.integers(1, 20),
)
def test_any_cloud_on_a_lattice(points, n):
    assert_same_map(np.array(points, dtype=np.float64), (0.0025, 0.0), n, 0.0075)
