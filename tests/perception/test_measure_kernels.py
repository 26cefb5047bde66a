"""measure()'s compiled path gives measure_reference()'s state bit for bit, on every kind of cloud.

Model fields (fresh, pressed, noisy), rendered camera clouds with and without their viewpoint,
tiny and one-point clouds, and clouds built for ties (equal heights, duplicate points, points
on cell edges). Bit for bit: every float of the state compared by its bytes, NaN included.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from perception_scenes import scene

from pinsa.config import PerceptionConfig, StationConfig
from pinsa.dough import Dough
from pinsa.dough.grid import reference_kernels
from pinsa.perception.measure import MAX_CELLS, measure, measure_reference
from pinsa.perception.segment import segment_dough
from pinsa.sim.model import field_cloud
from pinsa.testing.clouds import dome_heights, render_cloud, view_from
from pinsa.types import DoughCloud, DoughState, Plane

FLAT = Plane((0.0, 0.0, 1.0), 0.0)
CFG = StationConfig()


def state_bytes(s: DoughState) -> bytes:
    floats = [s.height_m, *s.highest_xy_m, *s.centroid_xy_m, *s.axis_xy, s.height_se_m]
    return np.array(floats, dtype=np.float64).tobytes() + np.int64(s.n_points).tobytes()


def assert_same(cloud: DoughCloud) -> None:
    for se in (True, False):
        fast = measure(cloud, standard_error=se)
        ref = measure_reference(cloud, standard_error=se)
        assert state_bytes(fast) == state_bytes(ref), (fast, ref)


def cloud_of(points, viewpoint=None) -> DoughCloud:
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return DoughCloud(pts, FLAT, len(pts), viewpoint)


@functools.cache
def model_clouds() -> list[DoughCloud]:
    """Fresh model doughs, the same pressed four times, and a noisy field."""
    out = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        dough = Dough.random(CFG.dough, rng, CFG.hand)
        out.append(field_cloud(dough, CFG.perception.above_plane_m))
        if seed < 3:
            for _ in range(4):
                cx, cy = measure(out[-1], standard_error=False).centroid_xy_m
                dough.press((cx + rng.uniform(-0.02, 0.02), cy), rng.uniform(-1.5, 1.5))
            out.append(field_cloud(dough, CFG.perception.above_plane_m))
    noisy = field_cloud(Dough.random(CFG.dough, np.random.default_rng(9), CFG.hand), 0.0005)
    noisy.points_m[:, 2] += np.random.default_rng(9).normal(0.0, 0.0005, len(noisy.points_m))
    out.append(noisy)
    return out


@pytest.fixture(scope="module")
def camera_clouds() -> list[DoughCloud]:
    """Segmented rendered clouds: the default view and two others, fresh and lumpy doughs."""
    out = []
    for seed, kw in ((0, {}), (1, {"lumps": 0, "yaw_rad": 1.2}), (2, {"peak_m": 0.03})):
        s = scene(seed, **kw)
        out.append(segment_dough(s.cloud, s.T_true, PerceptionConfig(), np.random.default_rng(0)))
    x = y = np.arange(-0.2, 0.2001, 0.002)
    rng = np.random.default_rng(4)
    h = dome_heights(x, y, center_xy_m=(0.03, 0.01), yaw_rad=-0.4, lumps=3, rng=rng)
    for tilt, azimuth in ((30.0, 0.0), (55.0, 120.0)):
        T = view_from(tilt, 0.9, azimuth_deg=azimuth)
        cam = render_cloud(h, x, y, T, scene().intrinsics, np.random.default_rng(5))
        out.append(segment_dough(cam, T, PerceptionConfig(), np.random.default_rng(0)))
    return out


@pytest.mark.parametrize("i", range(10))
def test_model_fields(i):
    assert_same(model_clouds()[i])


def test_camera_clouds_with_and_without_their_viewpoint(camera_clouds):
    for cloud in camera_clouds:
        assert cloud.viewpoint_m is not None
        assert_same(cloud)
        assert_same(dataclasses.replace(cloud, viewpoint_m=None))


def test_a_viewpoint_below_every_top_casts_no_shadow_and_one_overhead_casts_long_ones(
    camera_clouds,
):
    cloud = camera_clouds[0]
    assert_same(dataclasses.replace(cloud, viewpoint_m=(0.5, 0.0, 0.001)))  # nothing cast
    assert_same(dataclasses.replace(cloud, viewpoint_m=(0.0, 0.0, 0.06)))  # shadows clipped


def test_float32_and_strided_clouds(camera_clouds):
    pts = camera_clouds[0].points_m
    assert_same(cloud_of(pts.astype(np.float32)))
    wide = np.column_stack([pts, pts[:, :1]])[:, :3]  # not contiguous
    assert_same(DoughCloud(wide, FLAT, len(wide), camera_clouds[0].viewpoint_m))


@pytest.mark.parametrize(
    "points",
    [
        [[0.01, 0.02, 0.03]],
        [[0.0, 0.0, 0.0]],
        [[-0.1234, 0.0567, 0.02], [-0.1234, 0.0567, 0.02]],
        [[0.0, 0.0, 0.01], [0.001, 0.0, 0.02], [0.002, 0.001, 0.03]],
        [[0.0, 0.0, 0.01], [0.05, 0.05, 0.01]],
        [[0.0, 0.0, 0.01], [0.0, 0.0, 0.02], [0.0, 0.0, 0.02], [0.0, 0.0, 0.01]],
    ],
    ids=["one", "one-at-origin", "duplicate", "three", "two-apart", "tied-heights"],
)
@pytest.mark.parametrize("viewpoint", [None, (0.5, 0.0, 0.7)])
def test_tiny_clouds(points, viewpoint):
    assert_same(cloud_of(points, viewpoint))


def test_ties_on_a_lattice():
    """Points on the cells' edges, many at one height, and heights one ulp apart."""
    rng = np.random.default_rng(3)
    ij = rng.integers(-20, 20, (3000, 2))
    xy = ij * 0.005  # on the edges of the 5 mm height cells (and of some 4 mm footprint cells)
    z = rng.choice([0.01, 0.02, 0.02, 0.03], 3000)
    z[::7] = np.nextafter(z[::7], 1.0)
    assert_same(cloud_of(np.column_stack([xy, z])))
    assert_same(cloud_of(np.column_stack([xy, np.full(3000, 0.02)]), (0.3, 0.1, 0.8)))


def test_a_cloud_too_wide_for_the_compiled_grid_goes_to_the_reference():
    pts = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, 0.02], [0.005 * 2100, 0.005 * 2100, 0.015]])
    assert MAX_CELLS < 2100 * 2100
    module = importlib.import_module("pinsa.perception.measure")
    assert module._compiled(pts, None, True) is None
    assert_same(cloud_of(pts))


def test_inside_reference_kernels_measure_runs_the_reference(monkeypatch, camera_clouds):
    def compiled(*args, **kwargs):
        raise AssertionError("the compiled path ran")

    # the module, not the function pinsa.perception re-exports under the same name
    monkeypatch.setattr(importlib.import_module("pinsa.perception.measure"), "_compiled", compiled)
    with reference_kernels():
        got = measure(camera_clouds[0])
    assert state_bytes(got) == state_bytes(measure_reference(camera_clouds[0]))
    with pytest.raises(AssertionError, match="compiled path ran"):
        measure(camera_clouds[0])


coords = st.integers(-12, 12).map(lambda k: k * 0.0025)  # half cells: many shared edges
heights = st.sampled_from([0.004, 0.01, 0.01, 0.02, 0.0200000001, 0.03])


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(coords, coords, heights), min_size=1, max_size=60),
    st.booleans(),
)
def test_any_small_cloud_of_ties(points, with_view):
    assert_same(cloud_of(points, (0.4, -0.1, 0.6) if with_view else None))
