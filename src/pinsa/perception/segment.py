"""Dough segmentation (paper 3.1): board frame, ROI crop, board plane by RANSAC, points above it.

Pipeline, on one core::

    camera cloud [--pixels that can see the ROI box--> their points]
      --T_board_camera--> board frame --ROI box--> roi points
      --RANSAC on a subsample--> plane hypothesis --least squares on all inliers (x2)--> plane
      --height above plane > above_plane_m--> candidate dough
      --drop floating points and specks--> DoughCloud

The cost grows with the points looked at (the crop), the ROI's points (the refits) and the
dough's; RANSAC scores ``ransac_iterations`` hypotheses on ``ransac_sample`` points whatever the
frame's size. A fixed camera knows which pixels can reach the ROI box
(``pinsa.perception.pixels``): given as ``pixels``, only those are looked at, and the result is
bit for bit the whole cloud's.

Dough is what lies more than ``above_plane_m`` above the fitted plane, not "whatever RANSAC
did not explain": the dough's rim lies within a few millimetres of the board, inside the inlier
band, and would be lost (the design notes measured ~19 % of the dough points there).

The numpy code of this module is the definition; ``segment_dough`` runs the same steps in
compiled loops (``pinsa.perception.segment_kernels``, numba, imported on the first call) that
give the same cloud bit for bit, the RANSAC draws still made here from the caller's generator.
The numpy steps run instead inside ``pinsa.dough.grid.reference_kernels()`` (or with
``PINSA_REFERENCE_KERNELS=1``), for clouds the loops leave to them (not float32/float64, not
C-contiguous, fewer than ``MIN_ROI_POINTS`` rows) and on a machine whose numpy products round
in an order the loops do not know (``arithmetic``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from pinsa.config import PerceptionConfig
from pinsa.dough.grid import reference_kernels_on
from pinsa.errors import ConfigError, InputError, PerceptionError
from pinsa.geometry import check_transform
from pinsa.types import DoughCloud, Plane

#: Fewer valid points than this in the ROI cannot hold a board plane and a dough.
MIN_ROI_POINTS = 500
#: The board must explain at least this fraction of the ROI points (sampled) to count as found.
MIN_PLANE_FRACTION = 0.10
#: Plane hypotheses tilted more than this from board z are rejected: the extrinsics say where
#: the board is, so a steep plane is a wall, a box side or the dough's flank.
MAX_TILT_DEG = 30.0
#: Half of the RANSAC hypotheses are drawn from points this close to the given board plane.
PRIOR_BAND_M = 0.01
#: A point more than this above every supported cell around it floats: an outlier or a
#: multipath return in front of the dough, not dough.
FLOAT_TOL_M = 0.01
#: Cell of the grids that find specks and floating points among the points above the plane.
SPECK_CELL_M = 0.005
#: Connected footprint blobs smaller than this are specks (depth noise above the threshold,
#: outliers, flying pixels), not dough.
MIN_BLOB_M2 = 4e-4
#: A dough with at least ``ROI_EDGE_POINTS`` points this close to a side or the top of the ROI
#: touches it: the crop may cut it there, so its footprint or its height is incomplete.
ROI_EDGE_MARGIN_M = 0.01
ROI_EDGE_POINTS = 10
#: Plane hypotheses scored together (``_score``): a (block, sample) matrix that fits in cache.
SCORE_BLOCK = 16
#: The faces of the ROI box ``roi_touched`` names, in its order.
ROI_FACES = ("x_min", "x_max", "y_min", "y_max", "top")
#: Largest speck grid (cells) the compiled path allocates; a wider one goes to the reference.
MAX_CELLS = 1 << 22


def _as_points(points_m: ArrayLike) -> NDArray[np.floating]:
    """Check the cloud's type and shape and return it as an (N, 3) view (no copy when possible)."""
    if not isinstance(points_m, np.ndarray):
        raise InputError(f"segment_dough: points_m must be a numpy array, got {type(points_m)}")
    if not np.issubdtype(points_m.dtype, np.floating):
        raise InputError(
            f"segment_dough: points_m must hold float metres, got dtype {points_m.dtype}"
        )
    if points_m.ndim not in (2, 3) or points_m.shape[-1] != 3:
        raise InputError(
            f"segment_dough: points_m must have shape (N, 3) or (H, W, 3), got {points_m.shape}"
        )
    return points_m.reshape(-1, 3)


def _rows(pts: NDArray[np.floating]) -> NDArray[Any] | None:
    """A C-contiguous (N, 3) array as (N,) opaque rows, or None.

    ``np.take`` on such rows is ~5x faster than fancy indexing of an (N, 3) array, and moves the
    same bytes.
    """
    if pts.ndim != 2 or not pts.flags.c_contiguous:
        return None
    return pts.view(np.dtype((np.void, pts.dtype.itemsize * pts.shape[1]))).reshape(-1)


def take_rows(pts: NDArray[np.floating], index: NDArray[np.intp]) -> NDArray[np.floating]:
    """``pts[index]`` for (N, 3) points, bit for bit."""
    rows = _rows(pts)
    if rows is None:
        return pts[index]
    return np.take(rows, index).view(pts.dtype).reshape(-1, pts.shape[1])


def _compress_rows(keep: NDArray[np.bool_], pts: NDArray[np.floating]) -> NDArray[np.floating]:
    """``np.compress(keep, pts, axis=0)`` for (N, 3) points, bit for bit."""
    rows = _rows(pts)
    if rows is None:
        return np.compress(keep, pts, axis=0)
    return np.compress(keep, rows).view(pts.dtype).reshape(-1, pts.shape[1])


def _bounds(lo: float, hi: float, dtype: np.dtype[Any]) -> tuple[Any, Any]:
    """Bounds in ``dtype`` that select exactly the ``dtype`` values in [lo, hi].

    A float32 value ``c`` is >= ``lo`` exactly when it is >= the least float32 >= ``lo``, and the
    comparison then runs in float32 instead of promoting the whole array to float64.
    """
    if dtype != np.float32:
        return lo, hi
    a, b = np.float32(lo), np.float32(hi)
    if float(a) < lo:
        a = np.nextafter(a, np.float32(np.inf))
    if float(b) > hi:
        b = np.nextafter(b, np.float32(-np.inf))
    return a, b


def _crop(
    pts: NDArray[np.floating], T: NDArray[np.float64], roi_m: tuple[float, ...]
) -> tuple[NDArray[np.floating], int]:
    """Board-frame points inside the ROI, and the number of valid input points.

    Invalid points (zero, NaN or infinite depth) are dropped here: a NaN fails every comparison,
    and a zero point is excluded by the positive-depth test whatever its board coordinates.
    """
    depth = pts[:, 2]
    valid = depth > 0  # False for 0 and NaN; +inf passes here and fails the ROI test below
    n_valid = int(np.count_nonzero(valid))
    if n_valid == 0:
        return np.empty((0, 3), dtype=pts.dtype), 0
    R = T[:3, :3].astype(pts.dtype)
    t = T[:3, 3]
    x0, x1, y0, y1, z0, z1 = roi_m
    keep = valid
    # One matrix-vector product per board axis is several times cheaper than transforming the
    # whole (N, 3) cloud; only the ROI survivors are transformed in full.
    with np.errstate(invalid="ignore", over="ignore"):
        for axis, lo, hi in ((2, z0, z1), (0, x0, x1), (1, y0, y1)):
            c = pts @ R[axis]
            a, b = _bounds(lo - t[axis], hi - t[axis], c.dtype)
            keep &= c >= a
            keep &= c <= b
        board = _compress_rows(keep, pts) @ R.T
    shift = t.astype(pts.dtype)
    for axis in range(3):  # column by column: a broadcast over rows of 3 is several times slower
        board[:, axis] += shift[axis]
    return board, n_valid


def _ransac(
    pts: NDArray[np.floating], cfg: PerceptionConfig, rng: np.random.Generator
) -> tuple[NDArray[np.float64], float, float]:
    """Best plane hypothesis on a subsample: (unit normal up, offset, fraction of inliers).

    Score = inliers - points clearly below the plane. The camera cannot see through the board, so
    the board is the lowest large plane; the penalty keeps a flat dough top (a plane parallel to
    the board with the board below it) from winning when the dough covers much of the ROI.
    """
    n = pts.shape[0]
    sample = take_rows(pts, rng.integers(0, n, min(cfg.ransac_sample, n))).astype(np.float64)
    # Guided sampling: the extrinsics put the board near z = 0, so half of the hypotheses are
    # drawn from points near it (most of them board), half from all points (in case the
    # extrinsics are off). With a dough covering much of the ROI, unguided triplets would
    # rarely be all-board within the iteration budget.
    n_iter = cfg.ransac_iterations
    near = np.flatnonzero(np.abs(sample[:, 2]) < PRIOR_BAND_M)
    n_guided = n_iter // 2 if near.size >= 3 else 0
    picks = np.concatenate(
        [
            near[rng.integers(0, max(near.size, 1), (n_guided, 3))],
            rng.integers(0, sample.shape[0], (n_iter - n_guided, 3)),
        ]
    )
    tri = sample[picks]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-12
    normals[ok] /= norm[ok, None]
    normals[normals[:, 2] < 0] *= -1.0  # every normal points up, so "above" means +distance
    ok &= normals[:, 2] >= np.cos(np.radians(MAX_TILT_DEG))
    offsets = -np.einsum("ij,ij->i", normals, tri[:, 0])
    inliers, below = _score(sample, normals, offsets, cfg.ransac_inlier_m)
    score = np.where(ok, inliers - below, -1)
    best = int(np.argmax(score))  # first maximum: deterministic
    return normals[best], float(offsets[best]), max(float(score[best]), 0.0) / sample.shape[0]


def _score(
    sample: NDArray[np.float64],
    normals: NDArray[np.float64],
    offsets: NDArray[np.float64],
    thr: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Per hypothesis: sampled points within ``thr`` of its plane, and points ``3 thr`` below.

    Hypotheses are scored in blocks of ``SCORE_BLOCK`` against the sample laid out by
    coordinate, so each block's (block, S) distance matrix stays in cache and its counts run
    along rows; the counts are those of the whole (S, iterations) matrix at once.
    """
    coords = np.ascontiguousarray(sample.T)
    inliers = np.empty(normals.shape[0], dtype=np.intp)
    below = np.empty(normals.shape[0], dtype=np.intp)
    for start in range(0, normals.shape[0], SCORE_BLOCK):
        block = slice(start, start + SCORE_BLOCK)
        dist = normals[block] @ coords
        dist += offsets[block, None]
        below[block] = np.count_nonzero(dist < -3.0 * thr, axis=1)
        np.abs(dist, out=dist)
        inliers[block] = np.count_nonzero(dist < thr, axis=1)
    return inliers, below


def _refit(
    pts: NDArray[np.floating], normal: NDArray[np.float64], offset: float, thr: float
) -> tuple[NDArray[np.float64], float, int]:
    """Total-least-squares plane through the full cloud's inliers of (normal, offset)."""
    dist = pts @ normal.astype(pts.dtype) + pts.dtype.type(offset)
    inl = _compress_rows(np.abs(dist) < thr, pts).astype(np.float64)
    if inl.shape[0] < 3:
        return normal, offset, inl.shape[0]
    mean = np.ones(inl.shape[0]) @ inl / inl.shape[0]  # BLAS; axis reductions are slower here
    for axis in range(3):  # column by column: a broadcast over rows of 3 is several times slower
        inl[:, axis] -= mean[axis]
    _, vecs = np.linalg.eigh(inl.T @ inl)
    n = vecs[:, 0]  # eigenvector of the smallest eigenvalue
    if n[2] < 0:
        n = -n
    return n, -float(n @ mean), inl.shape[0]


#: ``_ransac``'s least z of a unit normal (``MAX_TILT_DEG``), as numpy computes it there.
_MIN_UP = float(np.cos(np.radians(MAX_TILT_DEG)))


def _ransac_compiled(
    pts: NDArray[np.floating], cfg: PerceptionConfig, rng: np.random.Generator
) -> tuple[NDArray[np.float64], float, float]:
    """``_ransac`` with its gathers, hypotheses and scoring in compiled loops.

    The same draws from ``rng`` in the same order; the norms and offsets of the hypotheses by
    the same numpy calls on arrays laid out as ``_ransac``'s (``einsum`` of a strided view).
    """
    import pinsa.perception.segment_kernels as sk

    n = pts.shape[0]
    sample, near = sk.ransac_sample(
        pts, rng.integers(0, n, min(cfg.ransac_sample, n)), PRIOR_BAND_M
    )
    n_iter = cfg.ransac_iterations
    n_guided = n_iter // 2 if near.size >= 3 else 0
    guided = rng.integers(0, max(near.size, 1), (n_guided, 3))
    free = rng.integers(0, sample.shape[0], (n_iter - n_guided, 3))
    tri, normals = sk.hypotheses(sample, near, guided, free)
    ok = sk.orient(normals, np.linalg.norm(normals, axis=1), _MIN_UP)
    offsets = -np.einsum("ij,ij->i", normals, tri[:, 0])
    inliers, below = _score_compiled(sample, normals, offsets, cfg.ransac_inlier_m)
    best, best_score = sk.pick(ok, inliers, below)
    return normals[best], float(offsets[best]), max(float(best_score), 0.0) / sample.shape[0]


def _score_compiled(
    sample: NDArray[np.float64],
    normals: NDArray[np.float64],
    offsets: NDArray[np.float64],
    thr: float,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``_score``'s counts from ``segment_kernels.score``; ``_score`` where it cannot decide."""
    import pinsa.perception.segment_kernels as sk

    inliers, below, decided = sk.score(sample, normals, offsets, float(thr), float(-3.0 * thr))
    if not decided:
        return _score(sample, normals, offsets, thr)
    return inliers, below


def _refit_compiled(
    pts: NDArray[np.floating],
    normal: NDArray[np.float64],
    offset: float,
    thr: float,
    arith: Arithmetic,
) -> tuple[NDArray[np.float64], float, int]:
    """``_refit`` with the inliers taken and their scatter summed in compiled loops."""
    import pinsa.perception.segment_kernels as sk

    dtype = pts.dtype
    inl = sk.plane_inliers(
        pts, normal.astype(dtype), dtype.type(offset), _compared(thr, dtype), arith.dot
    )
    if inl.shape[0] < 3:
        return normal, offset, inl.shape[0]
    if arith.column_sums and inl.shape[0] >= MIN_ROI_POINTS:
        mean = sk.column_sums(inl) / inl.shape[0]
    else:
        mean = np.ones(inl.shape[0]) @ inl / inl.shape[0]
    if arith.gram_q and inl.shape[0] >= MIN_ROI_POINTS:
        scatter = sk.gram(inl, mean, arith.gram_q)
    else:
        sk.centre(inl, mean)
        scatter = inl.T @ inl
    _, vecs = np.linalg.eigh(scatter)
    n = vecs[:, 0]
    if n[2] < 0:
        n = -n
    return n, -float(n @ mean), inl.shape[0]


def _drop_floaters(points: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Mask of the points at most ``FLOAT_TOL_M`` above the surface around them.

    The surface near a point is the highest lower-median height among the 3x3 cells around its
    cell, counting cells with at least two points; a lower median of two or more points ignores
    one high outlier. Steep walls are kept: a wall point is never above the top next to it.
    """
    ij = np.floor(points[:, :2] / SPECK_CELL_M).astype(np.intp)
    ij -= ij.min(axis=0)
    nx, ny = (int(v) + 1 for v in ij.max(axis=0))
    flat = ij[:, 1] * nx + ij[:, 0]
    z = points[:, 2]
    z_lo, z_span = float(z.min()), float(np.ptp(z))
    order = np.argsort(flat + (0.5 * (z - z_lo) / z_span if z_span > 0 else 0.0), kind="stable")
    counts = np.bincount(flat, minlength=nx * ny)
    starts = np.cumsum(counts) - counts
    supported = counts >= 2
    ref = np.full(nx * ny, -np.inf)
    ref[supported] = z[order[starts[supported] + (counts[supported] - 1) // 2]]
    around = ndimage.maximum_filter(ref.reshape(ny, nx), size=3, mode="constant", cval=-np.inf)
    return z <= around.ravel()[flat] + FLOAT_TOL_M


def _drop_specks(xy: NDArray[np.floating]) -> NDArray[np.bool_]:
    """Mask of the points whose footprint blob is at least ``MIN_BLOB_M2``."""
    ij = np.floor(xy / SPECK_CELL_M).astype(np.intp)
    ij -= ij.min(axis=0)
    shape = tuple(int(v) for v in ij.max(axis=0) + 1)
    flat = ij[:, 1] * shape[0] + ij[:, 0]
    occupied = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape[1], shape[0]) > 0
    labels, n_blobs = ndimage.label(occupied, structure=np.ones((3, 3), dtype=bool))
    if n_blobs == 0:
        return np.zeros(xy.shape[0], dtype=bool)
    sizes = np.bincount(labels.ravel(), minlength=n_blobs + 1)
    big = sizes * SPECK_CELL_M**2 >= MIN_BLOB_M2
    big[0] = False
    return big[labels.ravel()[flat]]


def _check_pixels(pixels: NDArray[np.integer], n_points: int) -> NDArray[np.intp]:
    """The pixel indices as intp, checked to be 1-D, integer and inside the cloud."""
    idx = np.asarray(pixels)
    if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
        raise InputError(
            f"segment_dough: pixels must be a 1-D array of point indices, got dtype {idx.dtype} "
            f"and shape {idx.shape}"
        )
    if idx.size and (int(idx.min()) < 0 or int(idx.max()) >= n_points):
        raise InputError(
            f"segment_dough: pixels index points {int(idx.min())}..{int(idx.max())}, but the "
            f"cloud has {n_points} (pixels from another camera's intrinsics?)"
        )
    return idx.astype(np.intp, copy=False)


def segment_dough(
    points_m: NDArray[np.floating],
    T_board_camera: NDArray[np.float64],
    cfg: PerceptionConfig,
    rng: np.random.Generator,
    pixels: NDArray[np.integer] | None = None,
) -> DoughCloud:
    """Segment the dough from a camera-frame cloud.

    Steps: drop invalid points (zero or NaN depth); map to the board frame; crop ``cfg.roi_m``;
    fit the board plane by RANSAC on ``cfg.ransac_sample`` points drawn with replacement
    (``cfg.ransac_iterations`` hypotheses, half of them from points within ``PRIOR_BAND_M`` of
    the given board plane, none tilted beyond ``MAX_TILT_DEG``; score = inliers within
    ``cfg.ransac_inlier_m`` minus points clearly below), then refit it twice by total least
    squares on the inliers of the full ROI cloud (each refit cuts the normal's error about
    3x: 0.14° -> 0.009° -> 0.003° on the benchmark frames); keep the points more than
    ``cfg.above_plane_m`` above it; drop floating points (more than ``FLOAT_TOL_M`` above the
    surface around them: outliers in front of the dough) and specks (footprint blobs under
    ``MIN_BLOB_M2`` on a ``SPECK_CELL_M`` grid: depth noise, outliers, flying pixels).

    The returned points are in the board frame, with x and y unchanged and z *replaced* by the
    signed distance above the fitted plane (the plane is within a degree or so of the board, so
    the xy shift this ignores is well below a millimetre).

    Args:
        points_m: (N, 3) or (H, W, 3) float camera-frame points, metres (OpenCV convention);
            zeros and NaNs are invalid.
        T_board_camera: 4x4 camera-to-board transform.
        cfg: ROI, thresholds and RANSAC settings.
        rng: the RANSAC sampler (same generator state, same result).
        pixels: flat indices of the only points to look at, sorted (for an organised cloud
            from a fixed camera: ``pinsa.perception.pixels.roi_box_pixels``, the pixels that
            can see the ROI box). When they hold every point that can fall in the ROI, the
            result is bit for bit that of the whole cloud, at the cost of these points only.

    Returns:
        The dough cloud, the fitted plane (board frame), the ROI point count and the camera
        centre in the cloud's coordinates (``viewpoint_m``).

    Raises:
        InputError: the cloud is not a float (N, 3)/(H, W, 3) array, or the transform is bad
            (``ConfigError``, a kind of it, for invalid ``cfg`` values).
        PerceptionError: no valid points, too few in the ROI, no board plane, or no dough on it.

    Example:
        >>> from pinsa.testing.clouds import default_view, dome_heights, render_cloud
        >>> T, K = default_view()
        >>> x = y = np.linspace(-0.1, 0.1, 101)
        >>> cloud = render_cloud(dome_heights(x, y), x, y, T, K, np.random.default_rng(0))
        >>> dough = segment_dough(cloud, T, PerceptionConfig(), np.random.default_rng(0))
        >>> bool(0.045 < dough.points_m[:, 2].max() < 0.06)
        True
    """
    pts = _as_points(points_m)
    T = check_transform(T_board_camera, "segment_dough: T_board_camera")
    check_settings(cfg)
    index = None if pixels is None else _check_pixels(pixels, pts.shape[0])
    return segment_checked(pts, index, T, cfg, rng, pixels_given=pixels is not None)


def check_settings(cfg: PerceptionConfig) -> None:
    """Raise ``ConfigError`` for settings ``segment_dough`` cannot work with."""
    try:
        cfg.validate()
    except ValueError as exc:
        raise ConfigError(f"segment_dough: bad perception settings: {exc}") from None


def segment_checked(
    pts: NDArray[np.floating],
    index: NDArray[np.intp] | None,
    T: NDArray[np.float64],
    cfg: PerceptionConfig,
    rng: np.random.Generator,
    *,
    pixels_given: bool,
) -> DoughCloud:
    """``segment_dough`` of checked arguments: (N, 3) points, rows, transform and settings.

    For ``CameraPerception``, which checks the transform and the rows once per calibration
    (and the settings with ``check_settings``). ``index`` are the rows of ``pts`` to look at
    (None: all); ``pixels_given`` says whether the messages speak of the pixels that can see
    the ROI (``segment_dough``'s ``pixels``) or of the cloud. The compiled loops
    (``segment_kernels``) run here unless ``arithmetic_of`` leaves the cloud to the numpy
    reference.
    """
    where = "the pixels that can see the ROI have" if pixels_given else "the cloud has"
    n_rows = pts.shape[0] if index is None else index.shape[0]
    arith = arithmetic_of(pts, n_rows)
    if arith is None:
        if index is not None:
            pts = take_rows(pts, index)
        roi, n_valid = _crop(pts, T, cfg.roi_m)
    else:
        roi, n_valid = _crop_compiled(pts, index, T, cfg.roi_m, arith)
    if n_valid == 0:
        raise PerceptionError(f"segment_dough: {where} no valid points (all zero or NaN)")
    if roi.shape[0] < MIN_ROI_POINTS:
        seen = " seen by the pixels that can see it" if pixels_given else ""
        raise PerceptionError(
            f"segment_dough: only {roi.shape[0]} of {n_valid} valid points{seen} fall in the "
            f"ROI {cfg.roi_m} (need {MIN_ROI_POINTS}); check the extrinsics and the ROI"
        )
    ransac = _ransac if arith is None else _ransac_compiled
    normal, offset, fraction = ransac(roi, cfg, rng)
    if fraction < MIN_PLANE_FRACTION:
        raise PerceptionError(
            f"segment_dough: no board plane in the ROI (best plane holds {fraction:.0%} of the "
            f"points, need {MIN_PLANE_FRACTION:.0%}); check the extrinsics and the ROI"
        )
    for _ in range(2):
        if arith is None:
            normal, offset, _n_inliers = _refit(roi, normal, offset, cfg.ransac_inlier_m)
        else:
            normal, offset, _n_inliers = _refit_compiled(
                roi, normal, offset, cfg.ransac_inlier_m, arith
            )
    if arith is None:
        height = roi @ normal.astype(roi.dtype) + roi.dtype.type(offset)
        above = height > cfg.above_plane_m
        if not np.any(above):
            raise _nothing_above(cfg)
        dough = _compress_rows(above, roi).astype(np.float64)
        dough[:, 2] = np.compress(above, height)
        dough = np.compress(_drop_floaters(dough), dough, axis=0)
        keep = _drop_specks(dough[:, :2]) if dough.shape[0] else np.zeros(0, dtype=bool)
        if not np.any(keep):
            raise _only_specks()
        dough = dough[keep]
    else:
        dough = _dough_compiled(roi, normal, offset, cfg, arith)
    plane = Plane(normal=(float(normal[0]), float(normal[1]), float(normal[2])), offset_m=offset)
    cam = T[:3, 3]
    viewpoint = (float(cam[0]), float(cam[1]), float(normal @ cam + offset))
    return DoughCloud(
        points_m=dough, plane=plane, n_roi_points=int(roi.shape[0]), viewpoint_m=viewpoint
    )


def _nothing_above(cfg: PerceptionConfig) -> PerceptionError:
    return PerceptionError(
        f"segment_dough: no dough on the board: nothing lies {cfg.above_plane_m * 1e3:.1f} mm "
        "above the fitted plane in the ROI"
    )


def _only_specks() -> PerceptionError:
    return PerceptionError(
        f"segment_dough: no dough on the board: only specks under {MIN_BLOB_M2 * 1e4:.0f} cm² "
        "lie above the fitted plane in the ROI"
    )


@dataclass(frozen=True)
class Arithmetic:
    """How numpy's products of points round on this machine, in ``segment_kernels``' terms.

    Attributes:
        dot: the ``segment_kernels.dot3`` order of ``pts @ x`` (BLAS ``gemv``).
        transform: the order of each entry of ``pts @ R.T`` (BLAS ``gemm``).
        gram_q: the row block of ``inl.T @ inl`` (BLAS ``syrk``) for ``segment_kernels.gram``,
            or 0 where its sum is not one ``gram`` knows (numpy then makes it).
        column_sums: whether ``np.ones(n) @ inl`` (BLAS ``gemv``) adds as
            ``segment_kernels.column_sums`` does (else numpy adds).
    """

    dot: int
    transform: int
    gram_q: int
    column_sums: bool


#: Row blocks (OpenBLAS's ``GEMM_Q``) ``arithmetic`` tries for ``segment_kernels.gram``.
GRAM_BLOCKS = (256, 128, 192, 320, 384, 512)
#: Rows of the probe arrays: over ``MIN_ROI_POINTS`` (the compiled path's least), with every
#: remainder of a 4-, 8- and 16-row unrolled loop, and for ``gram`` the halved last blocks.
_PROBE_ROWS = (500, 501, 502, 503, 509, 515, 4099)
_GRAM_ROWS = (500, 513, 700, 769, 1030, 4099, 20011)


@functools.cache
def arithmetic(dtype: np.dtype[Any]) -> Arithmetic | None:
    """The orders numpy's products of ``dtype`` points follow here, or None if not known ones.

    Found once per process and dtype: numpy's ``pts @ x``, ``pts @ R.T`` and (float64)
    ``inl.T @ inl`` and ``np.ones(n) @ inl`` against each order of ``segment_kernels`` on
    random points of the sizes the compiled path meets, bit for bit. None (no order agrees for
    the first two) leaves ``dtype`` clouds to the numpy reference.
    """
    import pinsa.perception.segment_kernels as sk

    dtype = np.dtype(dtype)
    rng = np.random.default_rng(20240613)
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0].astype(dtype)
    probes = []
    for n in _PROBE_ROWS:
        p = rng.uniform(-0.6, 0.6, (n, 3)) + np.array([0.0, 0.1, 0.9])
        probes.append(p.astype(dtype))

    def first(agrees: Any) -> int | None:
        return next((order for order in sk.DOT3_ORDERS if agrees(order)), None)

    dot = first(
        lambda o: all(
            np.array_equal(p @ rot[j], sk.dot_rows(p, rot[j], o)) for p in probes for j in range(3)
        )
    )
    transform = first(
        lambda o: all(np.array_equal(p @ rot.T, sk.transform_rows(p, rot, o)) for p in probes)
    )
    if dot is None or transform is None:
        return None
    zero = np.zeros(3)
    grams = [rng.normal(size=(n, 3)) * 0.01 for n in _GRAM_ROWS]
    gram_q = next(
        (
            q
            for q in GRAM_BLOCKS
            if all(np.array_equal(g.T @ g, sk.gram(g, zero, q)) for g in grams)
        ),
        0,
    )
    sums = all(np.array_equal(np.ones(g.shape[0]) @ g, sk.column_sums(g)) for g in grams)
    return Arithmetic(dot, transform, gram_q, sums)


def arithmetic_of(pts: NDArray[np.floating], n_rows: int) -> Arithmetic | None:
    """``arithmetic`` for a cloud the compiled path takes, or None (the numpy reference).

    It takes float32 and float64 C-contiguous clouds of at least ``MIN_ROI_POINTS`` rows
    (fewer cannot hold a board and a dough; numpy's products of a handful of rows may round
    otherwise), outside ``pinsa.dough.grid.reference_kernels()``.
    """
    if (
        reference_kernels_on()
        or pts.dtype not in (np.float32, np.float64)
        or not pts.flags.c_contiguous
        or n_rows < MIN_ROI_POINTS
    ):
        return None
    return arithmetic(pts.dtype)


def _compared(thr: float, dtype: np.dtype[Any]) -> float:
    """``thr`` as numpy compares a ``dtype`` array with it (a Python float: in ``dtype``)."""
    return float(np.result_type(dtype, thr).type(thr))


def _crop_compiled(
    pts: NDArray[np.floating],
    index: NDArray[np.intp] | None,
    T: NDArray[np.float64],
    roi_m: tuple[float, ...],
    arith: Arithmetic,
) -> tuple[NDArray[np.floating], int]:
    """``_crop`` of ``pts[index]`` (all of ``pts`` for None) in one compiled pass."""
    import pinsa.perception.segment_kernels as sk

    dtype = pts.dtype
    R = T[:3, :3].astype(dtype)
    t = T[:3, 3]
    lo = np.empty(3, dtype)
    hi = np.empty(3, dtype)
    for axis in range(3):
        a, b = roi_m[2 * axis], roi_m[2 * axis + 1]
        lo[axis], hi[axis] = _bounds(a - t[axis], b - t[axis], dtype)
    rows = np.empty(0, np.intp) if index is None else index
    board, n_valid = sk.crop(
        pts, rows, index is None, R, lo, hi, t.astype(dtype), arith.dot, arith.transform
    )
    return board, int(n_valid)


def _dough_compiled(
    roi: NDArray[np.floating],
    normal: NDArray[np.float64],
    offset: float,
    cfg: PerceptionConfig,
    arith: Arithmetic,
) -> NDArray[np.float64]:
    """The points above the plane less floaters and specks, in compiled loops."""
    import pinsa.perception.segment_kernels as sk

    dtype = roi.dtype
    thr = _compared(cfg.above_plane_m, dtype)
    dough = sk.above_plane(roi, normal.astype(dtype), dtype.type(offset), thr, arith.dot)
    if dough.shape[0] == 0:
        raise _nothing_above(cfg)
    ok, floats = sk.floating(dough, SPECK_CELL_M, FLOAT_TOL_M, MAX_CELLS)
    dough = sk.take(dough, floats if ok else _drop_floaters(dough))
    if dough.shape[0] == 0:
        raise _only_specks()
    ok, keep = sk.big_blobs(dough, SPECK_CELL_M, SPECK_CELL_M**2, MIN_BLOB_M2, MAX_CELLS)
    if not ok:
        keep = _drop_specks(dough[:, :2])
    if not np.any(keep):
        raise _only_specks()
    out: NDArray[np.float64] = sk.take(dough, keep)
    return out


def roi_touched(cloud: DoughCloud, roi_m: tuple[float, ...]) -> tuple[str, ...]:
    """The faces of the ROI box the dough touches (``ROI_FACES``, in that order), or ().

    A face is touched when at least ``ROI_EDGE_POINTS`` dough points lie within
    ``ROI_EDGE_MARGIN_M`` of it: for the sides in board x and y, for the top in board z (each
    point's height above the fitted plane taken back to the board frame, where the crop was
    made). The bottom is the board's side of the box and is never touched by dough.

    Args:
        cloud: a segmented cloud (``segment_dough``).
        roi_m: the ROI it was cropped with (xmin, xmax, ymin, ymax, zmin, zmax); with only
            the first four, the top is not tested.

    Example:
        >>> from pinsa.types import Plane
        >>> y = np.linspace(-0.05, 0.05, 20)  # 20 points 5 mm inside x_max, 5 cm up
        >>> pts = np.column_stack([np.full(20, 0.215), y, np.full(20, 0.05)])
        >>> cloud = DoughCloud(pts, Plane((0.0, 0.0, 1.0), 0.0), 20)
        >>> roi_touched(cloud, (-0.22, 0.22, -0.22, 0.22, -0.03, 0.15))
        ('x_max',)
        >>> roi_touched(cloud, (-0.22, 0.22, -0.22, 0.22, -0.03, 0.055))
        ('x_max', 'top')
    """
    x0, x1, y0, y1 = roi_m[:4]
    z1 = roi_m[5] if len(roi_m) >= 6 else np.inf
    p = np.asarray(cloud.points_m, dtype=np.float64).reshape(-1, 3)
    n = np.asarray(cloud.plane.normal, dtype=np.float64)
    # the height h = n . p_board + offset above the plane, solved for the board z of p_board
    z_board = (p[:, 2] - cloud.plane.offset_m - n[0] * p[:, 0] - n[1] * p[:, 1]) / n[2]
    m = ROI_EDGE_MARGIN_M
    near = (
        p[:, 0] < x0 + m,
        p[:, 0] > x1 - m,
        p[:, 1] < y0 + m,
        p[:, 1] > y1 - m,
        z_board > z1 - m,
    )
    return tuple(
        face
        for face, hit in zip(ROI_FACES, near, strict=True)
        if int(np.count_nonzero(hit)) >= ROI_EDGE_POINTS
    )
