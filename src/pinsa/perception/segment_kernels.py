"""Compiled (numba) loops of ``pinsa.perception.segment``: crop, frame check, RANSAC, refit, clean.

``segment_dough`` (and ``CameraPerception``'s frame check) run these in place of their numpy
references and get the same cloud bit for bit: the same points in the same order, the same
plane. Three kinds of arithmetic meet that bar in three ways:

- **Point by point** (the ROI box test, the board transform, the height above the plane, the
  frame check's depth under the board): numpy does these with BLAS (``pts @ R[axis]``,
  ``pts @ R.T``), whose kernels round a 3-term dot product in a way of their own: with or
  without fused multiply-adds, in one order or another. ``dot3`` holds the orders met so far;
  ``pinsa.perception.segment`` runs numpy's product and each ``dot3`` next to each other on
  probe arrays once per process and uses the one that agrees, bit for bit, or the numpy
  reference where none does.
- **Sums over all the inliers** (the refit's mean ``np.ones(n) @ inl`` and scatter matrix
  ``inl.T @ inl``): ``column_sums`` and ``gram`` follow OpenBLAS's ``dgemv_n`` and ``syrk``
  (Haswell kernels: pairs of rows into one accumulator; a fused multiply-add chain per block
  of ``GEMM_Q`` rows, blocks added in order), checked the same way; elsewhere numpy sums.
- **Counts only** (RANSAC's inliers and points below each hypothesis): ``score`` needs no
  rounding of numpy's: it brackets each distance between bounds that hold whatever order BLAS
  adds in, counts what the bracket decides, and says so when a distance lies too close to a
  threshold to be decided (never on the benchmark frames; numpy then scores).

RANSAC's hypotheses (``hypotheses``, ``orient``) are numpy's elementwise products and
quotients, the same by construction; their norms and offsets stay numpy's reductions, and its
draws numpy's generator. The grids of ``_drop_floaters`` and ``_drop_specks`` are integer work
and comparisons and come out the same by construction (``floating``, ``big_blobs``). No kernel
here calls one of another module (numba's on-disk cache would not notice that module
changing). ``tests/perception/test_segment_kernels.py`` compares the two paths.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.core import types
from numba.extending import intrinsic
from numpy.typing import NDArray

B = NDArray[np.bool_]
F = NDArray[np.floating]
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: ``dot3`` orders: ``(a0 x0 + a1 x1) + a2 x2``, rounded after every operation ...
PLAIN = 0
#: ... ``fma(a2, x2, fma(a0, x0, a1 x1))`` ...
FMA_MIDDLE = 1
#: ... and ``fma(a2, x2, fma(a1, x1, a0 x0))``, a multiply-add chain from the first term.
FMA_CHAIN = 2
#: Every order ``dot3`` knows, in the order they are tried.
DOT3_ORDERS = (PLAIN, FMA_MIDDLE, FMA_CHAIN)
#: ``score``'s bracket, in units of the sum of the terms' magnitudes: 2 x gamma_3 (any order
#: of a 3-term dot product, fused or not, is within gamma_3 = 3u / (1 - 3u) of the exact
#: value, u = 2^-53) and room for the bracket's own rounding.
SCORE_SLACK = 1e-15


def _fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    """``a * b + c`` rounded once (LLVM's ``llvm.fma``: the FMA instruction, else libm's)."""
    if not (isinstance(a, types.Float) and a == b == c):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.fma(*args)

    return a(a, b, c), codegen


#: ``fma(a, b, c)``: ``a * b + c`` rounded once, in compiled code of three equal float types.
fma: Any = intrinsic(_fma)


@njit(cache=True, inline="always")
def dot3(order: int, a0: Any, a1: Any, a2: Any, x0: Any, x1: Any, x2: Any) -> Any:
    """``a . x`` of 3 terms in the operand type, in one of the ``DOT3_ORDERS``."""
    if order == PLAIN:
        return (a0 * x0 + a1 * x1) + a2 * x2
    if order == FMA_MIDDLE:
        return fma(a2, x2, fma(a0, x0, a1 * x1))
    return fma(a2, x2, fma(a1, x1, a0 * x0))


@njit(cache=True)
def dot_rows(pts: F, x: F, order: int) -> F:
    """``pts @ x`` of (N, 3) points by ``dot3``: the probe's view of numpy's ``gemv``."""
    n = pts.shape[0]
    out = np.empty(n, pts.dtype)
    for k in range(n):
        out[k] = dot3(order, pts[k, 0], pts[k, 1], pts[k, 2], x[0], x[1], x[2])
    return out


@njit(cache=True)
def transform_rows(pts: F, R: F, order: int) -> F:
    """``pts @ R.T`` of (N, 3) points by ``dot3``: the probe's view of numpy's ``gemm``."""
    n = pts.shape[0]
    out = np.empty((n, 3), pts.dtype)
    for k in range(n):
        for j in range(3):
            out[k, j] = dot3(order, pts[k, 0], pts[k, 1], pts[k, 2], R[j, 0], R[j, 1], R[j, 2])
    return out


@njit(cache=True)
def check_counts(
    depth: F, pts: F, index: I64, row: F, below_m: float, order: int
) -> tuple[int, int]:
    """The frame check's counts over the ROI pixels ``index`` of a flat frame.

    Returns:
        ``(n_ok, n_below)``: the pixels with depth > 0, and those of them whose point's board z
        (``pts[k] . row``, ``row`` the board z row of the rotation in the points' type) is under
        ``below_m`` (compared in float64, as numpy compares an array with a float64 scalar).
    """
    n_ok = 0
    n_below = 0
    for i in range(index.shape[0]):
        k = index[i]
        if depth[k] > 0:
            n_ok += 1
            z = dot3(order, pts[k, 0], pts[k, 1], pts[k, 2], row[0], row[1], row[2])
            if np.float64(z) < below_m:
                n_below += 1
    return n_ok, n_below


@njit(cache=True)
def crop(
    pts: F,
    index: I64,
    every: bool,
    R: F,
    lo: F,
    hi: F,
    shift: F,
    dot_order: int,
    transform_order: int,
) -> tuple[F, int]:
    """``_crop`` of the points ``pts[index]`` (``every``: all of ``pts``).

    A point is valid when its depth is > 0 and kept when, in addition, its rotated coordinates
    (``dot_order``: numpy's ``pts @ R[axis]``) lie in ``[lo, hi]`` on each board axis (bounds in
    the points' type); a kept point is rotated again as numpy's ``pts @ R.T`` rotates
    (``transform_order``) and shifted, in the points' type.

    Returns:
        ``(board, n_valid)``: the kept points, board frame, in input order, and the number of
        valid points.
    """
    n = pts.shape[0] if every else index.shape[0]
    out = np.empty((n, 3), pts.dtype)
    m = 0
    n_valid = 0
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    for i in range(n):
        k = i if every else index[i]
        p0, p1, p2 = pts[k, 0], pts[k, 1], pts[k, 2]
        valid = p2 > 0  # False for 0 and NaN
        n_valid += valid
        # all three tests, without branches between them: ~25 % faster than stopping early
        c0 = dot3(dot_order, p0, p1, p2, r00, r01, r02)
        c1 = dot3(dot_order, p0, p1, p2, r10, r11, r12)
        c2 = dot3(dot_order, p0, p1, p2, r20, r21, r22)
        keep = valid & (c0 >= lo[0]) & (c0 <= hi[0]) & (c1 >= lo[1]) & (c1 <= hi[1])
        if keep & (c2 >= lo[2]) & (c2 <= hi[2]):
            out[m, 0] = dot3(transform_order, p0, p1, p2, r00, r01, r02) + shift[0]
            out[m, 1] = dot3(transform_order, p0, p1, p2, r10, r11, r12) + shift[1]
            out[m, 2] = dot3(transform_order, p0, p1, p2, r20, r21, r22) + shift[2]
            m += 1
    return out[:m], n_valid


@njit(cache=True)
def ransac_sample(pts: F, rows: I64, band_m: float) -> tuple[F64, I64]:
    """``_ransac``'s sample ``pts[rows]`` as float64, and which of it lies within ``band_m``."""
    n = rows.shape[0]
    sample = np.empty((n, 3))
    near = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        k = rows[i]
        sample[i, 0] = pts[k, 0]
        sample[i, 1] = pts[k, 1]
        sample[i, 2] = pts[k, 2]
        if abs(sample[i, 2]) < band_m:
            near[m] = i
            m += 1
    return sample, near[:m]


@njit(cache=True)
def hypotheses(sample: F64, near: I64, guided: I64, free: I64) -> tuple[F64, F64]:
    """``_ransac``'s triplets and their (unnormalised) normals, as numpy makes them.

    The triplets are ``sample[near[guided]]`` then ``sample[free]``, as an (n, 3, 3) array;
    each normal is ``np.cross(b - a, c - a)``: ``(u1 v2 - u2 v1, u2 v0 - u0 v2, u0 v1 - u1 v0)``,
    every product rounded.
    """
    n_g = guided.shape[0]
    n = n_g + free.shape[0]
    tri = np.empty((n, 3, 3))
    normals = np.empty((n, 3))
    for h in range(n):
        for c in range(3):
            k = near[guided[h, c]] if h < n_g else free[h - n_g, c]
            tri[h, c, 0] = sample[k, 0]
            tri[h, c, 1] = sample[k, 1]
            tri[h, c, 2] = sample[k, 2]
        u0 = tri[h, 1, 0] - tri[h, 0, 0]
        u1 = tri[h, 1, 1] - tri[h, 0, 1]
        u2 = tri[h, 1, 2] - tri[h, 0, 2]
        v0 = tri[h, 2, 0] - tri[h, 0, 0]
        v1 = tri[h, 2, 1] - tri[h, 0, 1]
        v2 = tri[h, 2, 2] - tri[h, 0, 2]
        normals[h, 0] = u1 * v2 - u2 * v1
        normals[h, 1] = u2 * v0 - u0 * v2
        normals[h, 2] = u0 * v1 - u1 * v0
    return tri, normals


@njit(cache=True)
def orient(normals: F64, norm: F64, min_up: float) -> B:
    """``_ransac``'s normals made unit (norm > 1e-12) and up, in place; which are up enough."""
    n = normals.shape[0]
    ok = np.empty(n, np.bool_)
    for h in range(n):
        ok[h] = norm[h] > 1e-12
        if ok[h]:
            for c in range(3):
                normals[h, c] /= norm[h]
        if normals[h, 2] < 0:
            for c in range(3):
                normals[h, c] *= -1.0
        ok[h] = ok[h] and normals[h, 2] >= min_up
    return ok


@njit(cache=True)
def pick(ok: B, inliers: I64, below: I64) -> tuple[int, int]:
    """The first hypothesis of the highest score (``inliers - below``, -1 where not ``ok``)."""
    best = 0
    best_score = inliers[0] - below[0] if ok[0] else -1
    for h in range(1, ok.shape[0]):
        v = inliers[h] - below[h] if ok[h] else -1
        if v > best_score:
            best = h
            best_score = v
    return best, best_score


@njit(cache=True)
def score(
    sample: F64, normals: F64, offsets: F64, thr: float, floor_m: float
) -> tuple[I64, I64, bool]:
    """``_score``'s counts: per hypothesis, sampled points within ``thr`` and under ``floor_m``.

    numpy's distance is ``fl(D + offset)``, ``D`` its BLAS dot product of normal and point; any
    order of those three terms lies within ``SCORE_SLACK / 2`` of the sum of their magnitudes
    from the exact value, so within the bracket ``[D' - m, D' + m]`` around this kernel's own
    ``D'``, and (adding the offset being monotone) numpy's distance within the bracket's
    distances. A comparison both ends of the bracket agree on is numpy's.

    Returns:
        ``(inliers, below, decided)``; ``decided`` False when some comparison was not (the
        counts are then not to be used).
    """
    n_h = normals.shape[0]
    n_s = sample.shape[0]
    x = np.ascontiguousarray(sample[:, 0])
    y = np.ascontiguousarray(sample[:, 1])
    z = np.ascontiguousarray(sample[:, 2])
    big_x = np.abs(x).max()
    big_y = np.abs(y).max()
    big_z = np.abs(z).max()
    inliers = np.empty(n_h, np.int64)
    below = np.empty(n_h, np.int64)
    decided = True
    for h in range(n_h):
        n0, n1, n2 = normals[h, 0], normals[h, 1], normals[h, 2]
        off = offsets[h]
        m = SCORE_SLACK * (abs(n0) * big_x + abs(n1) * big_y + abs(n2) * big_z)
        n_in = 0
        n_out = 0
        n_below = 0
        n_above = 0
        for s in range(n_s):
            d = n0 * x[s] + n1 * y[s] + n2 * z[s]
            d_lo = (d - m) + off
            d_hi = (d + m) + off
            n_in += (d_hi < thr) & (d_lo > -thr)
            n_out += (d_lo >= thr) | (d_hi <= -thr)
            n_below += d_hi < floor_m
            n_above += d_lo >= floor_m
        inliers[h] = n_in
        below[h] = n_below
        if n_in + n_out != n_s or n_below + n_above != n_s:
            decided = False
    return inliers, below, decided


@njit(cache=True)
def plane_inliers(pts: F, normal: F, offset: Any, thr: float, order: int) -> F64:
    """``_refit``'s inliers: the points with ``|pts @ normal + offset| < thr``, as float64.

    ``normal`` and ``offset`` in the points' type, the distance in it (``order``: numpy's
    ``gemv``), compared with ``thr`` (the value numpy compares with, as float64).
    """
    n = pts.shape[0]
    out = np.empty((n, 3))
    m = 0
    for k in range(n):
        p0, p1, p2 = pts[k, 0], pts[k, 1], pts[k, 2]
        d = dot3(order, p0, p1, p2, normal[0], normal[1], normal[2]) + offset
        if abs(d) < thr:
            out[m, 0] = p0
            out[m, 1] = p1
            out[m, 2] = p2
            m += 1
    return out[:m]


@njit(cache=True)
def column_sums(pts: F64) -> F64:
    """``np.ones(n) @ pts`` of (n, 3) points as OpenBLAS's ``dgemv_n`` adds them.

    Each column runs through one accumulator, two rows added together first, four rows a step
    (``t += p[j] + p[j + 1]; t += p[j + 2] + p[j + 3]``), the last ``n % 4`` one by one.
    """
    n = pts.shape[0]
    t0 = t1 = t2 = 0.0  # the three columns side by side: three independent chains of adds
    j = 0
    while j + 4 <= n:
        t0 += pts[j, 0] + pts[j + 1, 0]
        t1 += pts[j, 1] + pts[j + 1, 1]
        t2 += pts[j, 2] + pts[j + 1, 2]
        t0 += pts[j + 2, 0] + pts[j + 3, 0]
        t1 += pts[j + 2, 1] + pts[j + 3, 1]
        t2 += pts[j + 2, 2] + pts[j + 3, 2]
        j += 4
    while j < n:
        t0 += pts[j, 0]
        t1 += pts[j, 1]
        t2 += pts[j, 2]
        j += 1
    out = np.empty(3)
    out[0], out[1], out[2] = t0, t1, t2
    return out


@njit(cache=True)
def centre(pts: F64, mean: F64) -> None:
    """``pts[:, axis] -= mean[axis]`` for each axis, in place."""
    for k in range(pts.shape[0]):
        pts[k, 0] -= mean[0]
        pts[k, 1] -= mean[1]
        pts[k, 2] -= mean[2]


@njit(cache=True)
def gram(pts: F64, mean: F64, q: int) -> F64:
    """``c.T @ c`` of the centred points ``c = pts - mean`` as OpenBLAS's ``dsyrk`` sums it.

    The rows go in blocks (``GEMM_Q`` = ``q`` rows, the last two blocks halved when fewer than
    ``2 q`` are left); in each block every entry is a fused multiply-add chain from zero, and
    the blocks' sums are added in order; the lower triangle is the upper one.
    """
    n = pts.shape[0]
    out = np.zeros((3, 3))
    start = 0
    while start < n:
        size = n - start
        if size >= 2 * q:
            size = q
        elif size > q:
            size = (size + 1) // 2
        a00 = a01 = a02 = a11 = a12 = a22 = 0.0
        for k in range(start, start + size):
            c0 = pts[k, 0] - mean[0]
            c1 = pts[k, 1] - mean[1]
            c2 = pts[k, 2] - mean[2]
            a00 = fma(c0, c0, a00)
            a01 = fma(c0, c1, a01)
            a02 = fma(c0, c2, a02)
            a11 = fma(c1, c1, a11)
            a12 = fma(c1, c2, a12)
            a22 = fma(c2, c2, a22)
        out[0, 0] += a00
        out[0, 1] += a01
        out[0, 2] += a02
        out[1, 1] += a11
        out[1, 2] += a12
        out[2, 2] += a22
        start += size
    out[1, 0] = out[0, 1]
    out[2, 0] = out[0, 2]
    out[2, 1] = out[1, 2]
    return out


@njit(cache=True)
def above_plane(pts: F, normal: F, offset: Any, thr: float, order: int) -> F64:
    """The dough candidates: points whose height ``pts @ normal + offset`` is over ``thr``.

    The height in the points' type (``order``: numpy's ``gemv``); each kept point as float64
    with its height in place of z.
    """
    n = pts.shape[0]
    out = np.empty((n, 3))
    m = 0
    for k in range(n):
        p0, p1, p2 = pts[k, 0], pts[k, 1], pts[k, 2]
        h = dot3(order, p0, p1, p2, normal[0], normal[1], normal[2]) + offset
        if h > thr:
            out[m, 0] = p0
            out[m, 1] = p1
            out[m, 2] = h
            m += 1
    return out[:m]


@njit(cache=True)
def _cells(points: F64, cell_m: float, max_cells: int) -> tuple[bool, int, int, I64]:
    """Flat cell (row-major, row = y) of each point's xy on the grid they span; ``ok``."""
    n = points.shape[0]
    i_lo = j_lo = np.iinfo(np.int64).max
    i_hi = j_hi = np.iinfo(np.int64).min
    col = np.empty(n, np.int64)
    row = np.empty(n, np.int64)
    for k in range(n):
        fx = np.floor(points[k, 0] / cell_m)
        fy = np.floor(points[k, 1] / cell_m)
        if not (abs(fx) < 2.0**50 and abs(fy) < 2.0**50):
            return False, 0, 0, col
        col[k] = int(fx)
        row[k] = int(fy)
        i_lo = min(i_lo, col[k])
        i_hi = max(i_hi, col[k])
        j_lo = min(j_lo, row[k])
        j_hi = max(j_hi, row[k])
    nx = i_hi - i_lo + 1
    ny = j_hi - j_lo + 1
    if nx > max_cells or ny > max_cells or nx * ny > max_cells:
        return False, 0, 0, col
    flat = np.empty(n, np.int64)
    for k in range(n):
        flat[k] = (row[k] - j_lo) * nx + (col[k] - i_lo)
    return True, nx, ny, flat


@njit(cache=True)
def floating(points: F64, cell_m: float, tol_m: float, max_cells: int) -> tuple[bool, B]:
    """``_drop_floaters``' mask: each point at most ``tol_m`` above the surface around it.

    The surface of a cell is its lower median height: the point at rank ``(count - 1) // 2``
    when the cell's points are sorted by the reference's key ``cell + 0.5 (z - z_min) / z_span``
    and, between equal keys, by input order (its stable argsort's pick); cells of one point have
    none. A point's surface is the highest of the 3x3 cells around its own.

    Returns:
        ``(ok, mask)``; ``ok`` False for a grid past ``max_cells`` cells.
    """
    n = points.shape[0]
    ok, nx, ny, flat = _cells(points, cell_m, max_cells)
    keep = np.zeros(n, np.bool_)
    if not ok:
        return False, keep
    z_lo = np.inf
    z_hi = -np.inf
    for k in range(n):
        z_lo = min(z_lo, points[k, 2])
        z_hi = max(z_hi, points[k, 2])
    z_span = z_hi - z_lo
    key = np.empty(n)
    for k in range(n):
        frac = 0.5 * (points[k, 2] - z_lo) / z_span if z_span > 0 else 0.0
        key[k] = flat[k] + frac
    size = nx * ny
    counts = np.zeros(size, np.int64)
    for k in range(n):
        counts[flat[k]] += 1
    starts = np.empty(size, np.int64)
    total = 0
    for f in range(size):
        starts[f] = total
        total += counts[f]
    # the points of each cell, in input order, then sorted by key (an insertion sort keeps the
    # input order between equal keys, as a stable sort does)
    order = np.empty(n, np.int64)
    fill = starts.copy()
    for k in range(n):
        order[fill[flat[k]]] = k
        fill[flat[k]] += 1
    ref = np.full(size, -np.inf)
    for f in range(size):
        c = counts[f]
        if c < 2:
            continue
        s = starts[f]
        for a in range(s + 1, s + c):
            v = order[a]
            b = a - 1
            while b >= s and key[order[b]] > key[v]:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = v
        ref[f] = points[order[s + (c - 1) // 2], 2]
    around = np.full(size, -np.inf)
    for i in range(ny):
        for j in range(nx):
            best = -np.inf
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    ii = i + di
                    jj = j + dj
                    if 0 <= ii < ny and 0 <= jj < nx:
                        best = max(best, ref[ii * nx + jj])
            around[i * nx + j] = best
    for k in range(n):
        keep[k] = points[k, 2] <= around[flat[k]] + tol_m
    return True, keep


@njit(cache=True)
def big_blobs(
    points: F64, cell_m: float, cell_area_m2: float, min_area_m2: float, max_cells: int
) -> tuple[bool, B]:
    """``_drop_specks``' mask: each point whose 8-connected footprint blob (xy) is big enough.

    A blob of ``k`` occupied cells is kept when ``k * cell_area_m2 >= min_area_m2`` (the
    reference's float64 product).

    Returns:
        ``(ok, mask)``; ``ok`` False for a grid past ``max_cells`` cells.
    """
    n = points.shape[0]
    ok, nx, ny, flat = _cells(points, cell_m, max_cells)
    keep = np.zeros(n, np.bool_)
    if not ok:
        return False, keep
    size = nx * ny
    occupied = np.zeros(size, np.bool_)
    for k in range(n):
        occupied[flat[k]] = True
    label = np.full(size, -1, np.int64)
    big = np.zeros(size, np.bool_)  # per label
    stack = np.empty(size, np.int64)
    n_labels = 0
    for f0 in range(size):
        if not occupied[f0] or label[f0] >= 0:
            continue
        label[f0] = n_labels
        stack[0] = f0
        top = 1
        cells = 0
        while top > 0:
            top -= 1
            f = stack[top]
            cells += 1
            i, j = divmod(f, nx)
            for di in range(-1, 2):
                for dj in range(-1, 2):
                    ii = i + di
                    jj = j + dj
                    if 0 <= ii < ny and 0 <= jj < nx:
                        g = ii * nx + jj
                        if occupied[g] and label[g] < 0:
                            label[g] = n_labels
                            stack[top] = g
                            top += 1
        big[n_labels] = cells * cell_area_m2 >= min_area_m2
        n_labels += 1
    for k in range(n):
        keep[k] = big[label[flat[k]]]
    return True, keep


@njit(cache=True)
def take(points: F64, mask: B) -> F64:
    """``points[mask]`` of (N, 3) float64 points."""
    m = 0
    for k in range(mask.shape[0]):
        m += mask[k]
    out = np.empty((m, 3))
    r = 0
    for k in range(mask.shape[0]):
        if mask[k]:
            out[r, 0] = points[k, 0]
            out[r, 1] = points[k, 1]
            out[r, 2] = points[k, 2]
            r += 1
    return out
