"""Square height maps of the dough around a point (paper 4 and 5), by direct binning or Delaunay.

A map has ``n_cells x n_cells`` square cells of ``cell_m`` centred on ``center_xy_m`` (the centre
cell is centred on it when ``n_cells`` is odd). Row = board y, column = board x, both increasing;
the value is the dough height in metres, 0 where there is no dough.

Two methods, one signature:

- ``"bin"`` (default, ~0.05 ms: ``pinsa.dough.grid.bin_heights``, compiled): each cell gets the
  mean height of the points in it; empty cells inside the footprint (the occupied cells closed
  with a 3x3 element and hole-filled) take the value of the nearest occupied cell (the indices
  of ``scipy.ndimage.distance_transform_edt``, ties resolved as there).
- ``"delaunay"`` (the paper's path, 0.1-1 s): linear interpolation on a Delaunay triangulation of
  the points, sampled on a ``fine_m`` (1 mm) grid, then each cell is the mean of its samples
  inside the triangulation. Like the paper it interpolates across the whole convex hull, so
  gaps and concave bays in the cloud get bridged.

Presets: ``PRESS_GRID`` (65 x 5 mm around a press point: the press-effect analysis) and
``PREDICTOR_GRID`` (35 x 1 cm around the centroid: the predictor input).

Example:
    >>> pts = np.array([[0.0, 0.0, 0.02], [0.012, 0.0, 0.01]])
    >>> m = height_map(pts, (0.0, 0.0), n_cells=3, cell_m=0.01)
    >>> m[1].tolist()  # the middle row: y = 0; columns x = -1, 0, +1 cm
    [0.0, 0.02, 0.01]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import Delaunay, QhullError

from pinsa.dough.grid import bin_heights
from pinsa.errors import InputError, PerceptionError

F64 = NDArray[np.float64]
Method = Literal["bin", "delaunay"]
METHODS: tuple[str, ...] = ("bin", "delaunay")


@dataclass(frozen=True)
class GridSpec:
    """A square map: ``n_cells`` per side of ``cell_m``."""

    n_cells: int
    cell_m: float

    @property
    def side_m(self) -> float:
        """Side length of the map."""
        return self.n_cells * self.cell_m


#: Press-effect analysis (paper 4): 65 x 65 cells of 5 mm (32.5 cm) around the press point.
PRESS_GRID = GridSpec(65, 0.005)
#: Predictor input (paper 5): 35 x 35 cells of 1 cm around the dough centroid.
PREDICTOR_GRID = GridSpec(35, 0.01)


def cell_centers(center_xy_m: ArrayLike, n_cells: int, cell_m: float) -> tuple[F64, F64]:
    """Board x of the columns and y of the rows of a map.

    Returns:
        ``(x_m, y_m)``, each (n_cells,), increasing.
    """
    cx, cy = (float(v) for v in np.asarray(center_xy_m, dtype=float))
    offsets = (np.arange(n_cells, dtype=np.float64) - (n_cells - 1) / 2.0) * cell_m
    return offsets + cx, offsets + cy


def _check(
    points_m: ArrayLike, center_xy_m: ArrayLike, n_cells: int, cell_m: float, method: str
) -> tuple[F64, tuple[float, float]]:
    if method not in METHODS:
        raise InputError(f"height_map: unknown method {method!r}; known: {', '.join(METHODS)}")
    if isinstance(n_cells, bool) or not isinstance(n_cells, int | np.integer) or n_cells < 1:
        raise InputError(f"height_map: n_cells must be a positive integer, got {n_cells!r}")
    if not (isinstance(cell_m, int | float) and math.isfinite(cell_m) and cell_m > 0):
        raise InputError(f"height_map: cell_m must be a positive number of metres, got {cell_m!r}")
    pts = np.asarray(points_m)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.issubdtype(pts.dtype, np.number):
        raise InputError(f"height_map: points_m must be an (N, 3) array, got shape {pts.shape}")
    c = np.asarray(center_xy_m, dtype=float)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise InputError(f"height_map: center_xy_m must be two finite numbers, got {c.tolist()}")
    return pts.astype(np.float64, copy=False), (float(c[0]), float(c[1]))


def _delaunay(pts: F64, lo: tuple[float, float], n: int, cell_m: float, fine_m: float) -> F64:
    k = max(1, round(cell_m / fine_m))  # fine samples per cell and axis
    step = cell_m / k
    margin = 2 * cell_m  # triangles reaching just past the border still inform edge cells
    side = n * cell_m
    near = (
        (pts[:, 0] >= lo[0] - margin)
        & (pts[:, 0] <= lo[0] + side + margin)
        & (pts[:, 1] >= lo[1] - margin)
        & (pts[:, 1] <= lo[1] + side + margin)
    )
    sub = pts[near]
    if sub.shape[0] < 3:
        return np.zeros((n, n))
    try:
        tri = Delaunay(sub[:, :2])
    except QhullError:
        raise PerceptionError(
            f"height_map: cannot triangulate the {sub.shape[0]} points near the map (collinear?)"
        ) from None
    interp = LinearNDInterpolator(tri, sub[:, 2], fill_value=np.nan)
    fx = lo[0] + (np.arange(n * k) + 0.5) * step
    fy = lo[1] + (np.arange(n * k) + 0.5) * step
    X, Y = np.meshgrid(fx, fy)
    fine = interp(X, Y).reshape(n, k, n, k)
    have = ~np.isnan(fine)
    counts = have.sum(axis=(1, 3))
    sums = np.where(have, fine, 0.0).sum(axis=(1, 3))
    out = np.zeros((n, n))
    np.divide(sums, counts, out=out, where=counts > 0)
    return out


def height_map(
    points_m: ArrayLike,
    center_xy_m: ArrayLike,
    n_cells: int,
    cell_m: float,
    method: Method = "bin",
    *,
    fine_m: float = 0.001,
) -> F64:
    """Square height map of the dough around ``center_xy_m`` (see the module docstring).

    Args:
        points_m: (N, 3) board-frame dough points, z = height above the board (a
            ``DoughCloud.points_m``).
        center_xy_m: board xy of the map's centre.
        n_cells: cells per side.
        cell_m: cell size.
        method: ``"bin"`` (fast, default) or ``"delaunay"`` (the paper's).
        fine_m: the Delaunay path's sampling step (paper: 1 mm).

    Returns:
        (n_cells, n_cells) heights in metres, row = y and column = x; 0 where there is no dough.

    Raises:
        InputError: bad shapes, sizes or method name.
        PerceptionError: the Delaunay path cannot triangulate the points.
    """
    pts, (cx, cy) = _check(points_m, center_xy_m, n_cells, cell_m, method)
    n = int(n_cells)
    lo = (cx - n * cell_m / 2.0, cy - n * cell_m / 2.0)
    if pts.shape[0] == 0:
        return np.zeros((n, n))
    if method == "delaunay":
        return _delaunay(pts, lo, n, cell_m, fine_m)
    return bin_heights(pts, (cx, cy), n, cell_m)


def press_height_map(points_m: ArrayLike, press_xy_m: ArrayLike, method: Method = "bin") -> F64:
    """The 65 x 65 map of 5 mm cells centred on a press point (paper 4)."""
    return height_map(points_m, press_xy_m, PRESS_GRID.n_cells, PRESS_GRID.cell_m, method)


def predictor_height_map(
    points_m: ArrayLike, centroid_xy_m: ArrayLike, method: Method = "bin"
) -> F64:
    """The 35 x 35 map of 1 cm cells centred on the dough centroid (paper 5, predictor input)."""
    return height_map(
        points_m, centroid_xy_m, PREDICTOR_GRID.n_cells, PREDICTOR_GRID.cell_m, method
    )
