"""The compiled segmentation gives the numpy reference's cloud, plane and state bit for bit.

Frames of the benchmark's kinds (the station's camera, the same through the Azure Kinect's
lens, a dough at the ROI's edge, a tiny dough, a board with no dough, a ROI the camera does not
see), float32 and float64, whole frames and the pixels that can see the ROI box, one frame and
a burst, rejected frames; then each kernel against the numpy step it replaces, ties included.
Bit for bit: points compared by their bytes, in order; the same exception and message where
the reference raises.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pinsa.config import StationConfig
from pinsa.dough.grid import reference_kernels
from pinsa.errors import PerceptionError
from pinsa.perception.pipeline import CameraPerception, FrameRejectedError
from pinsa.perception.pixels import roi_box_pixels
from pinsa.perception.segment import (
    FLOAT_TOL_M,
    MAX_CELLS,
    MIN_BLOB_M2,
    SPECK_CELL_M,
    arithmetic,
    segment_dough,
)
from pinsa.testing.clouds import default_view, dome_heights, render_cloud, view_from
from pinsa.types import Calibration, DoughCloud, DoughState, Frame, Intrinsics

seg = importlib.import_module("pinsa.perception.segment")
sk = importlib.import_module("pinsa.perception.segment_kernels")

CONFIG = StationConfig()
CFG = CONFIG.perception
GRID = np.arange(-0.2, 0.2001, 0.002)
WIDE_GRID = np.arange(-0.26, 0.2601, 0.002)
_, STATION_K = default_view()
#: One Azure Kinect DK's depth lens (NFOV unbinned), as ``benchmarks/bench_perception.py``.
KINECT_K = Intrinsics(
    640, 576, 504.6, 504.7, 332.8, 348.8,
    (0.548, -0.021, 0.0, 0.0, -0.0027, 0.890, 0.086, -0.0139),
)  # fmt: skip

pytestmark = pytest.mark.skipif(
    arithmetic(np.dtype(np.float32)) is None or arithmetic(np.dtype(np.float64)) is None,
    reason="numpy's products round here in an order segment_kernels does not know: "
    "segmentation runs its numpy reference only",
)


@dataclasses.dataclass(frozen=True)
class Shot:
    name: str
    frame: Frame
    calibration: Calibration


def _frame(name, h, grid, T, K, seed, T_used=None) -> Shot:
    cloud = render_cloud(h, grid, grid, T, K, np.random.default_rng(seed))
    frame = Frame(cloud[..., 2].copy(), cloud, np.zeros(cloud.shape[:2], np.uint8), K, 0.0)
    T_used = T if T_used is None else T_used
    return Shot(name, frame, Calibration(T_used, T_used, 0.1, (0, 1)))


@functools.cache
def shots() -> dict[str, Shot]:
    """Rendered frames, one of each kind (~0.1 s each)."""
    T, _ = default_view()
    rng = np.random.default_rng(3)
    dome = dome_heights(GRID, GRID, center_xy_m=(0.02, -0.01), yaw_rad=0.5, lumps=4, rng=rng)
    edge = dome_heights(
        WIDE_GRID, WIDE_GRID, center_xy_m=(0.17, 0.0), yaw_rad=1.0, lumps=4, rng=rng
    )
    tiny = dome_heights(
        GRID, GRID, center_xy_m=(-0.05, 0.04), semi_axes_m=(0.02, 0.015), peak_m=0.01
    )
    error = np.eye(4)
    error[:3, 3] = (0.002, -0.001, 0.004)
    out = [
        _frame("station", dome, GRID, T, STATION_K, 0, error @ T),
        _frame("kinect lens", dome, GRID, T, KINECT_K, 1, error @ T),
        _frame("full view 30", dome, GRID, view_from(30.0, 1.0), STATION_K, 2),
        _frame("roi edge", edge, WIDE_GRID, T, STATION_K, 3),
        _frame("tiny dough", tiny, GRID, T, STATION_K, 4),
        _frame("no dough", np.zeros_like(dome), GRID, T, STATION_K, 5),
    ]
    return {s.name: s for s in out}


def cloud_bytes(c: DoughCloud) -> tuple:
    return (c.points_m.dtype, c.points_m.shape, c.points_m.tobytes(), c.plane, c.n_roi_points,
            c.viewpoint_m)  # fmt: skip


def state_bytes(s: DoughState) -> tuple:
    floats = [s.height_m, *s.highest_xy_m, *s.centroid_xy_m, *s.axis_xy, s.height_se_m]
    return (np.array(floats).tobytes(), s.n_points, *cloud_bytes(s.cloud))


def outcome(fn, as_bytes):
    """What ``fn()`` gives: its value as bytes, or the type and message of what it raised."""
    try:
        return as_bytes(fn())
    except PerceptionError as exc:
        return type(exc), str(exc)


def rng_of(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def assert_same(fn, as_bytes=cloud_bytes):
    """``fn()`` compiled and inside ``reference_kernels()``: the same (``fn`` makes its rng)."""
    fast = outcome(fn, as_bytes)
    with reference_kernels():
        ref = outcome(fn, as_bytes)
    assert fast == ref
    return fast


def no_compiled_kernels(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("a compiled kernel ran")

    for name in ("crop", "check_counts", "score", "plane_inliers", "above_plane", "floating"):
        monkeypatch.setattr(sk, name, boom)


NAMES = ("station", "kinect lens", "full view 30", "roi edge", "tiny dough", "no dough")


@pytest.mark.parametrize("name", NAMES)
def test_camera_perception(name):
    s = shots()[name]
    perception = CameraPerception(CONFIG)
    got = assert_same(
        lambda: perception.measure(s.frame, s.calibration, np.random.default_rng(0)), state_bytes
    )
    if name == "no dough":
        assert got[0] is PerceptionError and "no dough" in got[1]
    else:
        assert got[1] > 0


@pytest.mark.parametrize("name", ("station", "kinect lens", "roi edge"))
def test_a_burst(name):
    s = shots()[name]
    burst = [
        dataclasses.replace(s.frame, depth_m=s.frame.depth_m * np.float32(1 + 1e-4 * k))
        for k in (1, 2)
    ]
    perception = CameraPerception(CONFIG)
    assert_same(
        lambda: perception.measure(s.frame, s.calibration, np.random.default_rng(1), burst),
        state_bytes,
    )


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name", ("station", "tiny dough", "roi edge"))
def test_segment_dough_whole_frame_and_pixels(name, dtype):
    s = shots()[name]
    T = s.calibration.T_board_camera
    pts = s.frame.points_m.astype(dtype)
    pixels = roi_box_pixels(s.frame.intrinsics, T, CFG.roi_m).index
    for px in (None, pixels):
        for seed in (0, 7):
            assert_same(lambda px=px, seed=seed: segment_dough(pts, T, CFG, rng_of(seed), px))


def test_a_roi_the_camera_does_not_see_and_a_frame_without_points():
    s = shots()["station"]
    T = s.calibration.T_board_camera
    away = dataclasses.replace(CFG, roi_m=(1.5, 1.9, 1.5, 1.9, -0.03, 0.15))
    got = assert_same(lambda: segment_dough(s.frame.points_m, T, away, np.random.default_rng(0)))
    assert got[0] is PerceptionError and "fall in the ROI" in got[1]
    none = np.zeros_like(s.frame.points_m)
    got = assert_same(lambda: segment_dough(none, T, CFG, np.random.default_rng(0)))
    assert "no valid points" in got[1]


def test_only_specks_above_the_board():
    s = shots()["no dough"]
    T = s.calibration.T_board_camera
    pts = s.frame.points_m.reshape(-1, 3).copy()
    board = pts @ T[:3, :3].T.astype(np.float32) + T[:3, 3].astype(np.float32)
    near = np.flatnonzero((np.abs(board[:, 0]) < 0.003) & (np.abs(board[:, 1]) < 0.003))
    pts[near] *= np.float32(0.97)  # a speck of a few pixels, 3 cm nearer the camera
    got = assert_same(lambda: segment_dough(pts, T, CFG, np.random.default_rng(0)))
    assert got[0] is PerceptionError and "specks" in got[1]


@pytest.mark.parametrize(
    "damage", ["dropped", "below", "empty"], ids=["dropped rows", "noise under the board", "empty"]
)
def test_rejected_frames_give_the_same_message(damage):
    s = shots()["station"]
    depth = s.frame.depth_m.copy()
    pts = s.frame.points_m.copy()
    if damage == "dropped":
        depth[100:500] = 0.0
        pts[100:500] = 0.0
    elif damage == "below":
        pts[::2, ::2] *= np.float32(1.05)  # a quarter of the pixels 5 % deeper: under the board
    else:
        depth[:] = 0.0
        pts[:] = 0.0
    frame = dataclasses.replace(s.frame, depth_m=depth, points_m=pts)
    perception = CameraPerception(CONFIG)
    got = assert_same(
        lambda: perception.measure(frame, s.calibration, np.random.default_rng(0)), state_bytes
    )
    assert got[0] is FrameRejectedError


def test_inside_reference_kernels_nothing_compiled_runs(monkeypatch):
    s = shots()["station"]
    perception = CameraPerception(CONFIG)
    with reference_kernels():
        before = state_bytes(perception.measure(s.frame, s.calibration, np.random.default_rng(0)))
    no_compiled_kernels(monkeypatch)
    with reference_kernels():
        again = state_bytes(perception.measure(s.frame, s.calibration, np.random.default_rng(0)))
    assert again == before
    with pytest.raises(AssertionError, match="compiled kernel ran"):
        perception.measure(s.frame, s.calibration, np.random.default_rng(0))


def test_the_compiled_path_leaves_small_and_odd_clouds_to_the_reference(monkeypatch):
    s = shots()["station"]
    T = s.calibration.T_board_camera
    no_compiled_kernels(monkeypatch)
    pts = s.frame.points_m.reshape(-1, 3)
    with pytest.raises(PerceptionError, match="fall in the ROI"):
        segment_dough(pts[:400], T, CFG, np.random.default_rng(0))  # too few rows
    wide = np.ascontiguousarray(np.concatenate([pts, pts], axis=1))[:, :3]  # not contiguous
    segment_dough(wide, T, CFG, np.random.default_rng(0))
    segment_dough(pts.astype(np.float16), T, CFG, np.random.default_rng(0))


def test_a_transform_changed_in_place_is_checked_again():
    s = shots()["station"]
    T = s.calibration.T_board_camera.copy()
    calibration = dataclasses.replace(s.calibration, T_board_camera=T)
    perception = CameraPerception(CONFIG)
    perception.measure(s.frame, calibration, np.random.default_rng(0))
    T[:3, 3] += 0.001
    assert_same(
        lambda: perception.measure(s.frame, calibration, np.random.default_rng(0)), state_bytes
    )


# --- the kernels, one by one -------------------------------------------------------------------


def test_the_probe_finds_the_orders_of_this_machine():
    for dtype in (np.float32, np.float64):
        a = arithmetic(np.dtype(dtype))
        assert a is not None
        assert a.dot in sk.DOT3_ORDERS and a.transform in sk.DOT3_ORDERS
    rng = np.random.default_rng(0)
    a64 = arithmetic(np.dtype(np.float64))
    for n in (500, 777, 5000, 60001):
        p = rng.normal(size=(n, 3))
        x = rng.normal(size=3)
        assert np.array_equal(p @ x, sk.dot_rows(p, x, a64.dot))
        if a64.gram_q:
            assert np.array_equal(p.T @ p, sk.gram(p, np.zeros(3), a64.gram_q))
        if a64.column_sums:
            assert np.array_equal(np.ones(n) @ p, sk.column_sums(p))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_ransac_makes_the_same_draws_and_picks_the_same_plane(dtype):
    rng = np.random.default_rng(4)
    for n in (600, 5000):
        board = np.column_stack([rng.uniform(-0.2, 0.2, (n, 2)), rng.normal(0.002, 0.0015, n)])
        board[: n // 3, 2] += rng.uniform(0.0, 0.05, n // 3)  # dough and clutter above it
        pts = board.astype(dtype)
        for seed in range(4):
            draws = [np.random.default_rng(seed), np.random.default_rng(seed)]
            fast = seg._ransac_compiled(pts, CFG, draws[0])
            ref = seg._ransac(pts, CFG, draws[1])
            assert fast[0].tobytes() == ref[0].tobytes() and fast[1:] == ref[1:]
            assert draws[0].bit_generator.state == draws[1].bit_generator.state


def test_scoring_near_the_thresholds_goes_to_numpy():
    """Distances exactly at +-thr and -3 thr cannot be bracketed: numpy's _score decides."""
    thr = CFG.ransac_inlier_m
    rng = np.random.default_rng(1)
    sample = rng.uniform(-0.2, 0.2, (4000, 3))
    sample[:, 2] = rng.choice([thr, -thr, -3.0 * thr, 0.0, 0.01], 4000)
    normals = np.tile([0.0, 0.0, 1.0], (16, 1))
    offsets = np.zeros(16)
    *_, decided = sk.score(sample, normals, offsets, thr, -3.0 * thr)
    assert not decided
    fast = seg._score_compiled(sample, normals, offsets, thr)
    ref = seg._score(sample, normals, offsets, thr)
    assert all(np.array_equal(a, b) for a, b in zip(fast, ref, strict=True))


def test_scoring_random_hypotheses():
    rng = np.random.default_rng(2)
    for n_h in (1, 5, 16, 64, 70):
        sample = rng.uniform(-0.2, 0.2, (4000, 3)) * (1.0, 1.0, 0.02)
        normals = rng.normal(size=(n_h, 3)) * (0.05, 0.05, 1.0)
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        offsets = rng.normal(0.0, 0.003, n_h)
        inliers, below, decided = sk.score(sample, normals, offsets, 0.003, -0.009)
        ref = seg._score(sample, normals, offsets, 0.003)
        assert decided
        assert np.array_equal(inliers, ref[0]) and np.array_equal(below, ref[1])


def _floaters_and_specks_same(pts: np.ndarray) -> None:
    ok, mask = sk.floating(pts, SPECK_CELL_M, FLOAT_TOL_M, MAX_CELLS)
    assert ok and np.array_equal(mask, seg._drop_floaters(pts))
    ok, keep = sk.big_blobs(pts, SPECK_CELL_M, SPECK_CELL_M**2, MIN_BLOB_M2, MAX_CELLS)
    assert ok and np.array_equal(keep, seg._drop_specks(pts[:, :2]))


def test_floaters_and_specks_on_a_lattice_of_ties():
    rng = np.random.default_rng(3)
    ij = rng.integers(-30, 30, (3000, 2))
    z = rng.choice([0.004, 0.01, 0.02, 0.02, 0.035], 3000)
    z[::5] = np.nextafter(z[::5], 1.0)
    _floaters_and_specks_same(np.column_stack([ij * SPECK_CELL_M, z]))  # on the cells' edges
    _floaters_and_specks_same(np.column_stack([ij * SPECK_CELL_M, np.full(3000, 0.02)]))
    _floaters_and_specks_same(np.array([[0.01, 0.02, 0.03]]))


coords = st.integers(-16, 16).map(lambda k: k * 0.0025)  # half cells: many shared edges
heights = st.sampled_from([0.004, 0.01, 0.01, 0.02, 0.0200000001, 0.03, 0.05])


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(coords, coords, heights), min_size=1, max_size=80))
def test_floaters_and_specks_of_any_small_cloud(points):
    _floaters_and_specks_same(np.array(points, dtype=np.float64).reshape(-1, 3))


def test_a_speck_grid_too_large_goes_to_the_reference():
    pts = np.array([[0.0, 0.0, 0.01], [SPECK_CELL_M * 2100, SPECK_CELL_M * 2100, 0.02]])
    assert MAX_CELLS < 2100 * 2100
    assert not sk.floating(pts, SPECK_CELL_M, FLOAT_TOL_M, MAX_CELLS)[0]
    assert not sk.big_blobs(pts, SPECK_CELL_M, SPECK_CELL_M**2, MIN_BLOB_M2, MAX_CELLS)[0]
