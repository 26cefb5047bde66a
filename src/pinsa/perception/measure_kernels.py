"""Compiled (numba) loops of ``pinsa.perception.measure``: height cells, footprint, hidden flank.

``measure`` runs these in place of its numpy reference (``measure_reference``) and gets the
same state bit for bit: each kernel does the reference's float operations in the reference's
order, and picks what the reference picks where values tie (see each kernel). The 3x3 closing
and the hole filling of the footprint are ``pinsa.dough.grid_kernels``'; ``measure`` calls them
between these kernels, as no kernel here calls one of another module (numba's on-disk cache
would not notice that module changing). ``tests/perception/test_measure_kernels.py`` compares
the two paths.

A kernel that meets what the reference handles only by accident (a non-finite coordinate, a
grid too large to allocate) returns ``ok = False`` and ``measure`` runs the reference instead.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

B = NDArray[np.bool_]
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: Coordinates, in cells, past which float cell indices stop being exact integers.
_LARGEST_CELL = 2.0**50


@njit(cache=True)
def cell_tops(pts: F64, cell_m: float, max_cells: int) -> tuple[bool, F64, F64, I64, I64, I64]:
    """The height cells of ``measure``'s reference ``_cell_tops``, from one pass over the points.

    The reference sorts the points by cell and, inside a cell, by height (one stable argsort of
    ``cell + 0.5 * (z - z_min) / z_span``), and takes the second-highest of each cell. Here each
    cell keeps its two greatest points under that same key, later points winning ties (as a
    stable sort puts them last), so the pick is the reference's even where two heights round to
    one key. Sums of x and y run over the points in input order, as ``np.bincount`` adds them.

    Args:
        pts: (N, 3) C-contiguous float64 points, N >= 1.
        cell_m: the height cell.
        max_cells: the largest grid (cells) to allocate; larger is ``ok = False``.

    Returns:
        ``(ok, xy, top_m, count, cell, of_point)``: the fields of the reference's ``_CellTops``
        (occupied cells in row-major order of the board-anchored grid); ``ok`` False (and empty
        arrays) for a non-finite coordinate or a grid past ``max_cells``.
    """
    n = pts.shape[0]
    fx = np.empty(n)
    fy = np.empty(n)
    lo_x = lo_y = z_lo = np.inf
    hi_x = hi_y = z_hi = -np.inf
    e_f = np.empty(0)
    e_i = np.empty(0, np.int64)
    fail = (False, np.empty((0, 2)), e_f, e_i, np.empty((0, 2), np.int64), e_i)
    for k in range(n):
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            return fail
        fx[k] = np.floor(x / cell_m)
        fy[k] = np.floor(y / cell_m)
        lo_x = min(lo_x, fx[k])
        hi_x = max(hi_x, fx[k])
        lo_y = min(lo_y, fy[k])
        hi_y = max(hi_y, fy[k])
        z_lo = min(z_lo, z)
        z_hi = max(z_hi, z)
    if max(abs(lo_x), abs(hi_x), abs(lo_y), abs(hi_y)) > _LARGEST_CELL:
        return fail
    nx = int(hi_x - lo_x) + 1
    ny = int(hi_y - lo_y) + 1
    if nx > max_cells or ny > max_cells or nx * ny > max_cells:
        return fail
    i0 = int(lo_x)
    j0 = int(lo_y)
    z_span = z_hi - z_lo
    flat = np.empty(n, np.int64)
    key = np.empty(n)
    for k in range(n):
        flat[k] = (int(fy[k]) - j0) * nx + (int(fx[k]) - i0)
        frac = 0.5 * (pts[k, 2] - z_lo) / z_span if z_span > 0 else 0.0
        key[k] = flat[k] + frac
    size = nx * ny
    counts = np.zeros(size, np.int64)
    first = np.zeros(size, np.int64)  # the cell's greatest point under (key, index)
    second = np.zeros(size, np.int64)  # ... and the next
    sx = np.zeros(size)
    sy = np.zeros(size)
    for k in range(n):
        f = flat[k]
        c = counts[f]
        if c == 0:
            first[f] = k
        elif key[k] >= key[first[f]]:
            second[f] = first[f]
            first[f] = k
        elif c == 1 or key[k] >= key[second[f]]:
            second[f] = k
        counts[f] = c + 1
        sx[f] += pts[k, 0]
        sy[f] += pts[k, 1]
    n_cells = 0
    for f in range(size):
        if counts[f] > 0:
            n_cells += 1
    xy = np.empty((n_cells, 2))
    top = np.empty(n_cells)
    count = np.empty(n_cells, np.int64)
    cell = np.empty((n_cells, 2), np.int64)
    rank = np.zeros(size, np.int64)
    r = 0
    for f in range(size):
        c = counts[f]
        if c == 0:
            continue
        rank[f] = r
        xy[r, 0] = sx[f] / c
        xy[r, 1] = sy[f] / c
        top[r] = pts[second[f] if c >= 2 else first[f], 2]
        count[r] = c
        cell[r, 0] = f % nx + i0
        cell[r, 1] = f // nx + j0
        r += 1
    of_point = np.empty(n, np.int64)
    for k in range(n):
        of_point[k] = rank[flat[k]]
    return True, xy, top, count, cell, of_point


@njit(cache=True)
def best_cell(top_m: F64, count: I64, min_support: int) -> int:
    """The highest cell with enough support, the first of equals (``np.argmax``'s pick)."""
    support = min(min_support, count.max())
    best = 0
    best_m = top_m[0] if count[0] >= support else -np.inf
    for c in range(1, top_m.shape[0]):
        v = top_m[c] if count[c] >= support else -np.inf
        if v > best_m:
            best = c
            best_m = v
    return best


@njit(cache=True)
def footprint_grid(
    pts: F64, cell_m: float, margin_m: float, max_cells: int
) -> tuple[bool, int, int, B]:
    """The occupancy grid of the reference's ``_footprint``: its first cell and the occupied cells.

    The grid covers the points' xy box grown by ``margin_m`` and one cell on every side.

    Returns:
        ``(ok, i0, j0, occupied)``: the board cell index of column 0 and of row 0, and the
        (ny, nx) cells holding a point; ``ok`` False for a grid past ``max_cells``.
    """
    n = pts.shape[0]
    min_x = min_y = np.inf
    max_x = max_y = -np.inf
    for k in range(n):
        min_x = min(min_x, pts[k, 0])
        max_x = max(max_x, pts[k, 0])
        min_y = min(min_y, pts[k, 1])
        max_y = max(max_y, pts[k, 1])
    a_x = np.floor((min_x - margin_m - cell_m) / cell_m)
    b_x = np.floor((max_x + margin_m + cell_m) / cell_m)
    a_y = np.floor((min_y - margin_m - cell_m) / cell_m)
    b_y = np.floor((max_y + margin_m + cell_m) / cell_m)
    lo_x, hi_x = min(a_x, b_x), max(a_x, b_x)
    lo_y, hi_y = min(a_y, b_y), max(a_y, b_y)
    empty = np.zeros((0, 0), np.bool_)
    if max(abs(lo_x), abs(hi_x), abs(lo_y), abs(hi_y)) > _LARGEST_CELL:
        return False, 0, 0, empty
    nx = int(hi_x - lo_x) + 1
    ny = int(hi_y - lo_y) + 1
    if nx > max_cells or ny > max_cells or nx * ny > max_cells:
        return False, 0, 0, empty
    i0 = int(lo_x)
    j0 = int(lo_y)
    occupied = np.zeros((ny, nx), np.bool_)
    for k in range(n):
        col = int(np.floor(pts[k, 0] / cell_m)) - i0
        row = int(np.floor(pts[k, 1] / cell_m)) - j0
        if not (0 <= col < nx and 0 <= row < ny):
            return False, 0, 0, empty
        occupied[row, col] = True
    return True, i0, j0, occupied


@njit(cache=True)
def with_hidden_dough(
    seen: B,
    i0: int,
    j0: int,
    cell_m: float,
    xy: F64,
    top_m: F64,
    count: I64,
    viewpoint_m: tuple[float, float, float],
    margin_m: float,
    hidden_fill: float,
) -> B:
    """``seen`` and the cells of its shadow the hidden far flank covers (``_hidden_dough``).

    Each supported height cell's top casts a ray from the viewpoint to the board, clipped to
    ``margin_m``; the ray is sampled at the reference's fractions (``np.linspace``'s values:
    ``k * (1 / n_steps)``, the last exactly 1) and the first ``hidden_fill`` of the stretch past
    the last seen sample is dough.
    """
    ny, nx = seen.shape
    size = ny * nx
    cam_x, cam_y, cam_z = viewpoint_m
    below = cam_z - 1e-3
    n_tops = top_m.shape[0]
    cast = np.empty(n_tops, np.int64)
    n_cast = 0
    for c in range(n_tops):
        if count[c] >= 2 and top_m[c] < below:
            cast[n_cast] = c
            n_cast += 1
    out = np.ascontiguousarray(seen).copy()
    if n_cast == 0:
        return out
    px = np.empty(n_cast)
    py = np.empty(n_cast)
    dx = np.empty(n_cast)
    dy = np.empty(n_cast)
    length = -np.inf
    for r in range(n_cast):
        c = cast[r]
        x, y = xy[c, 0], xy[c, 1]
        f = cam_z / (cam_z - top_m[c])
        run_x = (cam_x + (x - cam_x) * f) - x
        run_y = (cam_y + (y - cam_y) * f) - y
        norm = np.sqrt(run_x * run_x + run_y * run_y)
        scale = min(1.0, margin_m / max(norm, 1e-12))
        px[r], py[r] = x, y
        dx[r] = (x + run_x * scale) - x
        dy[r] = (y + run_y * scale) - y
        length = max(length, min(norm, margin_m))
    n_steps = int(np.ceil(length / (cell_m / 2.0))) + 1
    step = 1.0 / n_steps
    frac = np.empty(n_steps)
    for s in range(n_steps - 1):
        frac[s] = (s + 1) * step
    frac[n_steps - 1] = 1.0
    seen_flat = np.ascontiguousarray(seen).reshape(size)
    out_flat = out.reshape(size)
    flat = np.empty(n_steps, np.int64)
    for r in range(n_cast):
        for s in range(n_steps):
            col = int(np.floor((px[r] + frac[s] * dx[r]) / cell_m)) - i0
            row = int(np.floor((py[r] + frac[s] * dy[r]) / cell_m)) - j0
            flat[s] = row * nx + col
        last = -1
        for s in range(n_steps):
            if 0 <= flat[s] < size and seen_flat[flat[s]]:
                last = s
        f_exit = frac[last] if last >= 0 else 0.0
        reach = f_exit + hidden_fill * (1.0 - f_exit)
        for s in range(last + 1, n_steps):
            if frac[s] <= reach and 0 <= flat[s] < size:
                out_flat[flat[s]] = True
    return out


@njit(cache=True)
def centred_cells(mask: B, i0: int, j0: int, cell_m: float) -> tuple[float, float, F64]:
    """Mean of the centres of the cells set in ``mask`` and each centre's offset from it.

    The centres are the reference's ``_Grid.centers`` (row-major); the mean is numpy's
    ``mean(axis=0)`` of them, which adds the rows one after the other.
    """
    ny, nx = mask.shape
    n = 0
    for i in range(ny):
        for j in range(nx):
            if mask[i, j]:
                n += 1
    d = np.empty((n, 2))
    k = 0
    for i in range(ny):
        for j in range(nx):
            if mask[i, j]:
                d[k, 0] = ((j + i0) + 0.5) * cell_m
                d[k, 1] = ((i + j0) + 0.5) * cell_m
                k += 1
    s_x = 0.0
    s_y = 0.0
    for k in range(n):
        s_x += d[k, 0]
        s_y += d[k, 1]
    mean_x = s_x / n
    mean_y = s_y / n
    for k in range(n):
        d[k, 0] -= mean_x
        d[k, 1] -= mean_y
    return mean_x, mean_y, d


@njit(cache=True)
def near_points(pts: F64, cell: I64, of_point: I64, best: int) -> F64:
    """The points of the 3x3 height cells around cell ``best``, in input order."""
    ci, cj = cell[best, 0], cell[best, 1]
    n = pts.shape[0]
    keep = np.zeros(n, np.bool_)
    m = 0
    for k in range(n):
        c = of_point[k]
        if abs(cell[c, 0] - ci) <= 1 and abs(cell[c, 1] - cj) <= 1:
            keep[k] = True
            m += 1
    out = np.empty((m, 3))
    r = 0
    for k in range(n):
        if keep[k]:
            out[r, 0], out[r, 1], out[r, 2] = pts[k, 0], pts[k, 1], pts[k, 2]
            r += 1
    return out
