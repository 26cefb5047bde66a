"""Compiled (numba) loops on cell grids: binning, 3x3 closing, hole filling, nearest cell.

The fast half of ``pinsa.dough.grid.bin_heights`` and of ``pinsa.perception.measure``'s
footprint. Each kernel gives, bit for bit, what the numpy/scipy reference it replaces gives: the
same float operations in the same order (a cell's sum is the sequential sum of its points in
input order, as ``np.bincount`` adds them), and, where the reference picks one of several equal
candidates, the same pick (``nearest_occupied`` follows ``scipy.ndimage``'s feature transform,
tie for tie). ``tests/dough/test_grid_kernels.py`` holds them to it.

The kernels are compiled on first use and cached on disk (``cache=True``: next to this file, or
under ``NUMBA_CACHE_DIR``), so only a process that finds no cache pays the compile: ~6 s for
these and ``pinsa.perception.measure_kernels`` together, against ~0.3 s to import numba and
load them from the cache (``benchmarks/bench_measure.py``). No kernel here calls one of another
module: numba's cache would not notice that module changing.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

B = NDArray[np.bool_]
F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


@njit(cache=True)
def dilate3(m: B) -> B:
    """3x3 binary dilation; outside the array counts as empty (separable: columns, then rows)."""
    ny, nx = m.shape
    cols = m.copy()
    for i in range(1, ny):
        for j in range(nx):
            cols[i, j] |= m[i - 1, j]
    for i in range(ny - 1):
        for j in range(nx):
            cols[i, j] |= m[i + 1, j]
    out = cols.copy()
    for i in range(ny):
        for j in range(1, nx):
            out[i, j] |= cols[i, j - 1]
        for j in range(nx - 1):
            out[i, j] |= cols[i, j + 1]
    return out


@njit(cache=True)
def erode3(m: B) -> B:
    """3x3 binary erosion; outside the array counts as empty, so the border cells go."""
    ny, nx = m.shape
    cols = np.zeros((ny, nx), np.bool_)
    for i in range(1, ny - 1):
        for j in range(nx):
            cols[i, j] = m[i - 1, j] & m[i, j] & m[i + 1, j]
    out = np.zeros((ny, nx), np.bool_)
    for i in range(1, ny - 1):
        for j in range(1, nx - 1):
            out[i, j] = cols[i, j - 1] & cols[i, j] & cols[i, j + 1]
    return out


@njit(cache=True)
def fill_holes(m: B) -> B:
    """``m`` with its holes filled: the empty cells no 4-connected empty path joins to the border.

    What ``scipy.ndimage.binary_fill_holes`` gives, and what labelling the empty cells
    (4-connected, ``ndimage.label``'s default) and keeping those off the border gives. A flood
    from the border over the empty cells, on a copy framed by a ring of cells taken as already
    flooded, so that no step needs a bounds check.
    """
    ny, nx = m.shape
    w = nx + 2
    flooded = np.ones((ny + 2) * w, np.bool_)  # the ring stays flooded: the flood never leaves
    for i in range(ny):
        for j in range(nx):
            flooded[(i + 1) * w + j + 1] = m[i, j]  # a dough cell blocks the flood like the ring
    stack = np.empty(ny * nx, np.int64)
    top = 0
    for i in range(ny):
        for j in range(nx):
            if (i == 0 or j == 0 or i == ny - 1 or j == nx - 1) and not m[i, j]:
                k = (i + 1) * w + j + 1
                flooded[k] = True
                stack[top] = k
                top += 1
    while top > 0:
        top -= 1
        k = stack[top]
        for nb in (k - 1, k + 1, k - w, k + w):
            if not flooded[nb]:
                flooded[nb] = True
                stack[top] = nb
                top += 1
    out = np.ones((ny, nx), np.bool_)
    for i in range(ny):
        for j in range(nx):
            if not m[i, j] and flooded[(i + 1) * w + j + 1]:
                out[i, j] = False
    return out


@njit(cache=True)
def solid(m: B) -> B:
    """``m`` closed with a 3x3 square (and kept), then hole-filled: measure's footprint."""
    return fill_holes(erode3(dilate3(m)) | m)


@njit(cache=True)
def nearest_occupied(occupied: B) -> tuple[I64, I64]:
    """Row and column of the nearest occupied cell of every cell (Euclidean, in cells).

    The indices ``scipy.ndimage.distance_transform_edt(~occupied, return_indices=True)``
    returns, ties included. It is the same separable transform (Maurer, Qi and Raghavan 2003,
    as ``scipy.ndimage`` implements it): along each column the nearest occupied cell, the upper
    one of two equally near; then along each row the lower envelope of the column results, the
    sites whose Voronoi cells the row does not cross dropped from a stack and each cell taking
    the first remaining site not farther than the next. The comparisons (``<= 0``, ``<=``) and
    their order are scipy's, and the coordinates integers, so int64 arithmetic gives what its
    doubles give. Cells of a grid without any occupied cell get row -1.
    """
    ny, nx = occupied.shape
    fr = np.full((ny, nx), -1, np.int64)
    fc = np.empty((ny, nx), np.int64)
    sites = np.empty(max(ny, nx), np.int64)
    for j in range(nx):
        n_sites = 0
        for i in range(ny):
            if occupied[i, j]:
                sites[n_sites] = i
                n_sites += 1
        k = 0
        for i in range(ny):
            fc[i, j] = j
            if n_sites == 0:
                continue
            while k < n_sites - 1 and (sites[k] - i) ** 2 > (sites[k + 1] - i) ** 2:
                k += 1
            fr[i, j] = sites[k]
    row_r = np.empty(nx, np.int64)
    h = np.empty(nx, np.int64)
    for i in range(ny):
        for j in range(nx):
            row_r[j] = fr[i, j]
            h[j] = (fr[i, j] - i) ** 2
        top = -1
        for j in range(nx):
            if row_r[j] < 0:
                continue
            while top >= 1:
                j1 = sites[top]
                j2 = sites[top - 1]
                a = j1 - j2
                b = j - j1
                c = a + b
                if c * h[j1] - b * h[j2] - a * h[j] - a * b * c <= 0:
                    break
                top -= 1
            top += 1
            sites[top] = j
        if top < 0:
            continue
        k = 0
        for j in range(nx):
            d1 = (sites[k] - j) ** 2 + h[sites[k]]
            while k < top:
                d2 = (sites[k + 1] - j) ** 2 + h[sites[k + 1]]
                if d1 <= d2:
                    break
                d1 = d2
                k += 1
            fr[i, j] = row_r[sites[k]]
            fc[i, j] = sites[k]
    return fr, fc


@njit(cache=True)
def bin_heights(pts: F64, lo_x: float, lo_y: float, n: int, cell_m: float) -> F64:
    """``pinsa.dough.grid.bin_heights_reference`` of float64 points, the map's corner given."""
    counts = np.zeros(n * n, np.int64)
    sums = np.zeros(n * n)
    for k in range(pts.shape[0]):
        col = np.floor((pts[k, 0] - lo_x) / cell_m)
        row = np.floor((pts[k, 1] - lo_y) / cell_m)
        if col >= 0 and col < n and row >= 0 and row < n:
            f = int(row * n + col)
            counts[f] += 1
            sums[f] += pts[k, 2]
    out = np.zeros((n, n))
    padded = np.zeros((n + 2, n + 2), np.bool_)
    occupied = np.zeros((n, n), np.bool_)
    any_occupied = False
    for f in range(n * n):
        if counts[f] > 0:
            i, j = divmod(f, n)
            out[i, j] = sums[f] / counts[f]
            occupied[i, j] = True
            padded[i + 1, j + 1] = True
            any_occupied = True
    if not any_occupied:
        return out
    filled = fill_holes(erode3(dilate3(padded)))
    to_fill = filled[1:-1, 1:-1] & ~occupied
    if to_fill.any():
        ri, ci = nearest_occupied(occupied)
        for i in range(n):
            for j in range(n):
                if to_fill[i, j]:
                    out[i, j] = out[ri[i, j], ci[i, j]]
    return out
