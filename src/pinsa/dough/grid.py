"""Points to a height grid: the cell-mean binning that both perception and the model use.

``perception.heightmap.height_map`` (its fast ``"bin"`` path) and ``Dough.from_cloud`` (a model of a
scan) share this one function, so a map and a model of the same cloud agree cell for cell.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

F64 = NDArray[np.float64]


def bin_heights(pts: F64, center_xy_m: tuple[float, float], n: int, cell_m: float) -> F64:
    """Square map of the mean height of the points in each cell, holes in the footprint filled.

    The map has ``n x n`` cells of ``cell_m`` centred on ``center_xy_m``; row = board y, column =
    board x, both increasing; 0 where there is no dough. Empty cells inside the footprint (the
    occupied cells closed with a 3x3 element and hole-filled) take the value of the nearest
    occupied cell.

    Args:
        pts: (N, 3) float64 board-frame points, z = height above the board.
        center_xy_m: board xy of the map's centre.
        n: cells per side.
        cell_m: cell size.

    Returns:
        (n, n) heights in metres.
    """
    cx, cy = center_xy_m
    lo = (cx - n * cell_m / 2.0, cy - n * cell_m / 2.0)
    if pts.shape[0] == 0:
        return np.zeros((n, n))
    col = np.floor((pts[:, 0] - lo[0]) / cell_m)
    row = np.floor((pts[:, 1] - lo[1]) / cell_m)
    inside = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    flat = (row[inside] * n + col[inside]).astype(np.intp)
    counts = np.bincount(flat, minlength=n * n).reshape(n, n)
    sums = np.bincount(flat, weights=pts[inside, 2], minlength=n * n).reshape(n, n)
    occupied = counts > 0
    out = np.zeros((n, n))
    out[occupied] = sums[occupied] / counts[occupied]
    if not occupied.any():
        return out
    padded = np.pad(occupied, 1)
    closed = ndimage.binary_closing(padded, structure=np.ones((3, 3), dtype=bool))
    to_fill = ndimage.binary_fill_holes(closed)[1:-1, 1:-1] & ~occupied
    if to_fill.any():
        # Indices of the nearest occupied cell for every cell (EDT of the empty mask).
        _, (ri, ci) = ndimage.distance_transform_edt(~occupied, return_indices=True)
        out[to_fill] = out[ri[to_fill], ci[to_fill]]
    return out
