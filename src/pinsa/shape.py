"""The flattened dough's shape: footprint area, aspect ratio, thickness uniformity, target IoU.

The paper flattens the dough "in its characteristic shape", an oblong pinsa. ``shape_of`` reads
that shape from a height map on a grid: the simulator's true field (``Dough.h_m``) or the final
scan's cloud rasterised by ``Dough.from_cloud`` (``shape_of_cloud``, which works on hardware).

- **Footprint**: the cells higher than ``min_height_m`` (default ``FOOTPRINT_MIN_HEIGHT_M``).
- **Aspect ratio**: major / minor axis of the footprint's second moments (the square root of the
  ratio of the eigenvalues of its covariance; a cell counts as a uniform square, so a small
  footprint is not taken for a line of points).
- **Thickness uniformity**: the standard deviation of the height over the footprint's cells.
- **IoU** with a target ellipse ``(a, b)``: full axis lengths in metres, ``a >= b``. The target is
  centred on the footprint's centroid with its long axis along the footprint's principal axis:
  the goal is the shape, not its place or heading on the board (the strategies do not choose
  where the dough lies). Both are rasterised on the map's own lattice, so an ellipse has IoU 1
  with itself whatever the cell size, and the part of the target past the map still counts.

Example:
    >>> import numpy as np
    >>> y, x = np.mgrid[-50:50, -50:50] * 0.002 + 0.001
    >>> disc = np.where(x**2 + y**2 <= 0.05**2, 0.02, 0.0)  # a 10 cm disc, 2 cm thick
    >>> s = shape_of(disc, 0.002, target_ellipse_m=(0.2, 0.1))
    >>> round(s.footprint_area_m2 * 1e4), round(s.aspect_ratio, 2), round(s.thickness_std_m, 6)
    (79, 1.0, 0.0)
    >>> round(s.iou, 2)  # the disc fills half of the 20 x 10 cm ellipse around it
    0.5
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pinsa.dough import Dough, DoughParams
from pinsa.errors import InputError

#: A cell belongs to the footprint when it is higher than this. The segmentation keeps only
#: points more than ``[perception] above_plane_m`` = 3 mm above the board: some 2 sigma of the
#: camera's 1.2-1.5 mm depth noise at the board, so board noise is not taken for dough. A
#: measured map has no dough under it, so the true map is cut at the same height to compare like
#: with like (the rim thinner than that is not seen by the camera either).
FOOTPRINT_MIN_HEIGHT_M = 0.003


@dataclass(frozen=True)
class Shape:
    """The shape of a dough's footprint on the board.

    Attributes:
        footprint_area_m2: area of the cells above the footprint height.
        aspect_ratio: major / minor axis from the footprint's second moments (1 for a disc;
            NaN for an empty footprint).
        thickness_std_m: standard deviation of the height over the footprint cells (NaN for
            an empty footprint).
        iou: intersection over union with the target ellipse, centred on the footprint's
            centroid and along its principal axis; None without a target.
    """

    footprint_area_m2: float
    aspect_ratio: float
    thickness_std_m: float
    iou: float | None = None

    def describe(self) -> str:
        """One line for a summary: area in cm^2, aspect, thickness spread in mm, IoU."""
        line = (
            f"footprint {self.footprint_area_m2 * 1e4:.0f} cm^2, aspect {self.aspect_ratio:.2f}, "
            f"thickness sd {self.thickness_std_m * 1000:.1f} mm"
        )
        return line + (f", IoU {self.iou:.2f}" if self.iou is not None else "")

    def to_dict(self) -> dict[str, Any]:
        """The shape for a JSON log (NaN as None)."""
        return {
            "footprint_area_m2": _finite(self.footprint_area_m2),
            "aspect_ratio": _finite(self.aspect_ratio),
            "thickness_std_m": _finite(self.thickness_std_m),
            "iou": None if self.iou is None else _finite(self.iou),
        }


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def shape_of(
    h_m: ArrayLike,
    cell_m: float,
    target_ellipse_m: Sequence[float] | None = None,
    min_height_m: float = FOOTPRINT_MIN_HEIGHT_M,
) -> Shape:
    """The shape of the height map ``h_m`` (rows along y, columns along x, square cells).

    Args:
        h_m: (ny, nx) heights in metres (a ``Dough``'s ``h_m``, or a rasterised cloud).
        cell_m: the grid's cell size.
        target_ellipse_m: the target's full axis lengths ``(a, b)``, ``a >= b``, in metres;
            None (or empty) for no IoU.
        min_height_m: a cell is in the footprint when it is higher than this.

    Returns:
        The footprint's area, aspect ratio, thickness spread and (with a target) IoU.

    Raises:
        InputError: the map is not 2-D, the cell size is not positive, or the target is not two
            positive lengths with ``a >= b``.
    """
    h = np.asarray(h_m, dtype=np.float64)
    if h.ndim != 2:
        raise InputError(f"shape_of: the height map must be 2-D, got shape {h.shape}")
    if not (math.isfinite(cell_m) and cell_m > 0):
        raise InputError(f"shape_of: cell_m must be a positive length, got {cell_m!r}")
    target = _check_target(target_ellipse_m)
    foot = h > min_height_m
    n = int(np.count_nonzero(foot))
    if n == 0:
        return Shape(0.0, math.nan, math.nan, 0.0 if target else None)
    rows, cols = np.nonzero(foot)
    xy = np.column_stack([cols + 0.5, rows + 0.5]) * cell_m  # cell centres, the map's corner at 0
    centroid = xy.mean(axis=0)
    # each cell is a uniform square: its own variance cell^2 / 12 along each axis
    cov = np.cov(xy.T, bias=True) + np.eye(2) * cell_m**2 / 12.0
    eigval, eigvec = np.linalg.eigh(cov)  # ascending
    aspect = math.sqrt(eigval[1] / eigval[0])
    thickness = float(h[foot].std())
    iou = None
    if target:
        iou = _ellipse_iou(xy, centroid, eigvec[:, 1], target, cell_m)
    return Shape(n * cell_m * cell_m, aspect, thickness, iou)


def shape_of_cloud(
    points_m: ArrayLike,
    params: DoughParams | None = None,
    target_ellipse_m: Sequence[float] | None = None,
    min_height_m: float = FOOTPRINT_MIN_HEIGHT_M,
) -> Shape:
    """The shape of a segmented cloud, rasterised as the twin planners see it.

    Args:
        points_m: (N, 3) board-frame dough points (a scan's ``DoughState.cloud.points_m``).
        params: the grid (``[dough]``: its cells and extent); the defaults when None.
        target_ellipse_m: see ``shape_of``.
        min_height_m: see ``shape_of``.

    Raises:
        InputError: see ``Dough.from_cloud`` and ``shape_of``.
    """
    dough = Dough.from_cloud(points_m, params)
    return shape_of(dough.h_m, dough.cell_m, target_ellipse_m, min_height_m)


def _check_target(target: Sequence[float] | None) -> tuple[float, float] | None:
    if target is None or len(target) == 0:
        return None
    if len(target) != 2:
        raise InputError(f"target ellipse must be two lengths (a, b), got {tuple(target)}")
    a, b = (float(v) for v in target)
    if not (math.isfinite(a) and math.isfinite(b) and a >= b > 0):
        raise InputError(
            f"target ellipse ({a:g}, {b:g}) must be two positive lengths in metres with a >= b"
        )
    return a, b


def _ellipse_iou(
    xy: np.ndarray,
    centroid: np.ndarray,
    axis: np.ndarray,
    target: tuple[float, float],
    cell_m: float,
) -> float:
    """IoU of the footprint cells ``xy`` with the target, both on the same lattice of cells."""
    a, b = target[0] / 2.0, target[1] / 2.0
    u = np.asarray(axis, dtype=np.float64)
    v = np.array([-u[1], u[0]])

    def inside(p: np.ndarray) -> np.ndarray:
        d = p - centroid
        return ((d @ u) / a) ** 2 + ((d @ v) / b) ** 2 <= 1.0

    both = int(np.count_nonzero(inside(xy)))
    # the target's own cells on the same lattice (centres at (k + 0.5) cell_m), the map's bounds
    # aside: a target reaching past the map still has its whole area
    lo = np.floor((centroid - a) / cell_m).astype(int) - 1
    hi = np.ceil((centroid + a) / cell_m).astype(int) + 1
    gx = (np.arange(lo[0], hi[0] + 1) + 0.5) * cell_m
    gy = (np.arange(lo[1], hi[1] + 1) + 0.5) * cell_m
    X, Y = np.meshgrid(gx, gy)
    ellipse = int(np.count_nonzero(inside(np.column_stack([X.ravel(), Y.ravel()]))))
    union = xy.shape[0] + ellipse - both
    return both / union if union else 0.0
