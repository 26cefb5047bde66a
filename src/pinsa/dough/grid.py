"""Points to a height grid: the cell-mean binning that both perception and the model use.

``perception.heightmap.height_map`` (its fast ``"bin"`` path) and ``Dough.from_cloud`` (a model of a
scan) share this one function, so a map and a model of the same cloud agree cell for cell.

``bin_heights`` runs compiled loops (``pinsa.dough.grid_kernels``, numba, imported on the first
call so that what never bins never imports numba); ``bin_heights_reference`` is the numpy and
scipy code they replace, kept as the definition they are tested against bit for bit. Inside
``reference_kernels()``, or in a process started with ``PINSA_REFERENCE_KERNELS=1``,
``bin_heights``, ``pinsa.perception.measure.measure`` and ``pinsa.perception.segment``'s
``segment_dough`` (with ``CameraPerception``'s frame check) run their references instead (the
benchmarks compare the two that way).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

F64 = NDArray[np.float64]

#: Environment variable: set to 1 to start with the numpy references (``reference_kernels``).
REFERENCE_ENV = "PINSA_REFERENCE_KERNELS"

_REFERENCE: ContextVar[bool] = ContextVar(
    "pinsa_reference_kernels", default=os.environ.get(REFERENCE_ENV, "0") not in ("", "0")
)


@contextmanager
def reference_kernels(on: bool = True) -> Iterator[None]:
    """Run ``bin_heights``, ``measure`` and ``segment_dough`` on their numpy references meanwhile.

    Args:
        on: False runs the compiled kernels inside the block whatever ``PINSA_REFERENCE_KERNELS``
            says.

    Example:
        >>> pts = np.array([[0.0, 0.0, 0.02]])
        >>> with reference_kernels():
        ...     slow = bin_heights(pts, (0.0, 0.0), 3, 0.01)
        >>> bool(np.array_equal(slow, bin_heights(pts, (0.0, 0.0), 3, 0.01)))
        True
    """
    token = _REFERENCE.set(on)
    try:
        yield
    finally:
        _REFERENCE.reset(token)


def reference_kernels_on() -> bool:
    """Whether ``bin_heights``, ``measure`` and ``segment_dough`` run their numpy references now."""
    return _REFERENCE.get()


def bin_heights(pts: F64, center_xy_m: tuple[float, float], n: int, cell_m: float) -> F64:
    """Square map of the mean height of the points in each cell, holes in the footprint filled.

    The map has ``n x n`` cells of ``cell_m`` centred on ``center_xy_m``; row = board y, column =
    board x, both increasing; 0 where there is no dough. Empty cells inside the footprint (the
    occupied cells closed with a 3x3 element and hole-filled) take the value of the nearest
    occupied cell. Bit for bit ``bin_heights_reference``, in compiled loops.

    Args:
        pts: (N, 3) float64 board-frame points, z = height above the board.
        center_xy_m: board xy of the map's centre.
        n: cells per side.
        cell_m: cell size.

    Returns:
        (n, n) heights in metres.
    """
    if (
        reference_kernels_on()
        or not isinstance(pts, np.ndarray)
        or pts.dtype != np.float64  # a float32 array's arithmetic stays float32 in the reference
        or pts.ndim != 2
        or pts.shape[1] < 3
        or not (n >= 1 and cell_m > 0)
    ):
        return bin_heights_reference(pts, center_xy_m, n, cell_m)
    cx, cy = center_xy_m
    lo = (cx - n * cell_m / 2.0, cy - n * cell_m / 2.0)
    if pts.shape[0] == 0:
        return np.zeros((n, n))
    import pinsa.dough.grid_kernels as grid_kernels

    out: F64 = grid_kernels.bin_heights(
        np.ascontiguousarray(pts), float(lo[0]), float(lo[1]), int(n), float(cell_m)
    )
    return out


def bin_heights_reference(pts: F64, center_xy_m: tuple[float, float], n: int, cell_m: float) -> F64:
    """``bin_heights`` in numpy and scipy: the definition the compiled loops are held to."""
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
