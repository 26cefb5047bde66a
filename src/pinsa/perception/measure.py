"""Dough state from a segmented cloud: height H, highest point, footprint centroid and spine axis.

Two choices differ from the paper's plain formulas, on purpose:

- **Height.** The paper's ``H = max z`` is the single highest point, so one flying pixel or
  multipath outlier decides when the dough is "flat". Here the points are binned into
  ``HEIGHT_CELL_M`` cells; each cell with at least ``MIN_CELL_SUPPORT`` points gets its
  *second-highest* height, and H is the highest cell. A single stray point in a cell cannot
  set H, nor can a lone point in an otherwise empty cell (no support). (``segment_dough``
  already drops points floating more than 1 cm above their surroundings.) On rendered sim
  doughs (1.5 mm noise) this is +0.3 ± 0.9 mm off the true peak, where the cell median was
  -0.6 ± 1.2 mm (down to -6 mm on narrow ridges) and the plain max +1.4 ± 0.9 mm.
- **Centroid and axis.** An oblique camera samples the slope facing it more densely than the far
  slope, so the mean and PCA of raw points drift toward the camera (by ~2 cm on the default
  station). Both are computed instead from the *footprint*: an occupancy grid of
  ``FOOTPRINT_CELL_M`` cells (closed with a 3x3 element and hole-filled), each occupied cell
  counting once whatever its point density. The camera also hides the foot of the far slope,
  which still pulls the footprint toward the camera (~4-9 mm, axis off by ~4-8°). When the cloud
  knows its viewpoint, that part is filled in from the geometry of the shadow: each height
  cell's top casts a ray down to the board; where the ray leaves the seen footprint, the dough
  goes on under it and is taken to cover the first ``HIDDEN_FILL`` (half) of the hidden stretch,
  the bound for a flank shaped like an elliptic arc (see ``_hidden_dough``). On rendered physics
  doughs, fresh and pressed, this leaves the centroid ~2-3 mm (worst 4 mm) and the axis ~1-2°
  (worst 7°) from the true footprint's. A far flank the camera sees whole casts its shadow
  inside the seen footprint, so nothing is added there.

H comes with a standard error (``DoughState.height_se_m``): from one frame, the depth noise of
the points in the 3x3 height cells around the highest one (residuals about a quadratic fit),
times ``SE_GAIN``; a fused burst's comes from the burst's own per-pixel spread instead
(``pinsa.perception.pipeline.burst_height_se``).

The numpy code of this module is the definition (``measure_reference``); ``measure`` runs the
same steps in compiled loops (``pinsa.perception.measure_kernels``: 5-7x faster on model fields
and camera clouds, ``benchmarks/bench_measure.py``) that give the same state bit for bit, and
falls back to the definition for what the loops leave to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pinsa.dough.grid import reference_kernels_on
from pinsa.errors import InputError, PerceptionError
from pinsa.geometry import principal_axis, principal_axis_about
from pinsa.types import DoughCloud, DoughState

#: Cell size of the height estimate: about 2-3 pixels across at the camera's ~0.9 m.
HEIGHT_CELL_M = 0.005
#: Points a height cell needs before it can hold the maximum.
MIN_CELL_SUPPORT = 3
#: Cell size of the footprint grid (centroid, axis): fine enough that the half-cell by which
#: occupancy overstates a visible edge stays small, coarse enough that the pixels cover it.
FOOTPRINT_CELL_M = 0.004
#: Fraction of the hidden stretch of a grazing ray, from where it leaves the seen footprint to
#: the board, that the dough's far flank is taken to cover (see ``_hidden_dough``).
HIDDEN_FILL = 0.5
#: How far beyond the seen footprint a shadow is followed (a 6 cm dough at 45° casts ~6 cm).
SHADOW_MARGIN_M = 0.08
#: H's standard error per unit of the depth noise of the points it is made of: H is the
#: second-highest point of the highest of several cells about as high, so it moves less than
#: one point does. Measured on independent noisy frames of static doughs (synthetic, three
#: views, 20-30 scans each): the spread of H was 0.29-0.65 (mostly 0.35-0.5) of that noise,
#: one frame or fused bursts alike (``benchmarks/bench_fusion.py`` reports the ratio).
SE_GAIN = 0.45
#: Residuals beyond this many robust sigmas are left out of the noise estimate.
SE_CLIP = 3.5
#: Fewest points in the 3x3 cells around the highest one for a noise estimate.
SE_MIN_POINTS = 12
#: Largest grid (cells) the compiled path allocates; a cloud spread wider goes to the reference
#: (a 10 m square of height cells: a cloud that has lost its ROI crop).
MAX_CELLS = 1 << 22


def _dilate3(m: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """3x3 binary dilation (outside the array counts as empty); slicing beats ndimage here.

    Separable: along rows, then along columns (the 3x3 square is the product of the two).
    """
    rows = m.copy()
    rows[1:] |= m[:-1]
    rows[:-1] |= m[1:]
    out = rows.copy()
    out[:, 1:] |= rows[:, :-1]
    out[:, :-1] |= rows[:, 1:]
    return out


def _erode3(m: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """3x3 binary erosion (outside the array counts as empty): separable, as ``_dilate3``."""
    rows = m.copy()
    rows[1:] &= m[:-1]
    rows[:-1] &= m[1:]
    rows[0] = rows[-1] = False
    out = rows.copy()
    out[:, 1:] &= rows[:, :-1]
    out[:, :-1] &= rows[:, 1:]
    out[:, 0] = out[:, -1] = False
    return out


def _solid(m: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Close ``m`` with a 3x3 square, then fill its holes (empty regions off the border)."""
    closed = _erode3(_dilate3(m)) | m
    labels, n_labels = ndimage.label(~closed)
    border = np.zeros(n_labels + 1, dtype=bool)
    border[labels[0]] = border[labels[-1]] = border[labels[:, 0]] = border[labels[:, -1]] = True
    return closed | ~border[labels]


@dataclass(frozen=True)
class _Grid:
    """A square grid anchored to the board (cell edges at multiples of ``cell_m``)."""

    i0: int  # board cell index (along x) of column 0
    j0: int  # board cell index (along y) of row 0
    nx: int
    ny: int
    cell_m: float

    @classmethod
    def covering(cls, xy: NDArray[np.float64], cell_m: float) -> _Grid:
        ij = np.floor(xy / cell_m)
        lo, hi = ij.min(axis=0), ij.max(axis=0)
        return cls(int(lo[0]), int(lo[1]), int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1, cell_m)

    def flat(self, xy: NDArray[np.float64]) -> NDArray[np.intp]:
        """Flat cell index (row-major, row = y) of points inside the grid."""
        col = np.floor(xy[:, 0] / self.cell_m).astype(np.intp) - self.i0
        row = np.floor(xy[:, 1] / self.cell_m).astype(np.intp) - self.j0
        return row * self.nx + col

    def mask(self, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(ny, nx) cells holding at least one of the points."""
        m = np.zeros(self.ny * self.nx, dtype=bool)
        m[self.flat(xy)] = True
        return m.reshape(self.ny, self.nx)

    def centers(self, mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        """(K, 2) board xy of the centres of the cells set in ``mask``."""
        rows, cols = np.nonzero(mask)
        return np.column_stack(
            [(cols + self.i0 + 0.5) * self.cell_m, (rows + self.j0 + 0.5) * self.cell_m]
        )


@dataclass(frozen=True)
class _CellTops:
    """Occupied height cells: mean xy of their points, second-highest height, point count.

    ``cell`` is each cell's board cell index (i along x, j along y: the cell spans
    ``[i, i + 1) * cell_m`` in x), ``of_point`` the row of ``xy`` each input point fell in.
    """

    xy: NDArray[np.float64]
    top_m: NDArray[np.float64]
    count: NDArray[np.intp]
    cell: NDArray[np.intp]
    of_point: NDArray[np.intp]


def _cell_tops(points_m: NDArray[np.float64], cell_m: float) -> _CellTops:
    xy, z = points_m[:, :2], points_m[:, 2]
    grid = _Grid.covering(xy, cell_m)
    flat = grid.flat(xy)
    # Sort by cell, then by height inside the cell: z scaled into [0, 0.5] and added to the
    # integer cell index orders by both in one argsort.
    z_lo, z_span = float(z.min()), float(np.ptp(z))
    key = flat + (0.5 * (z - z_lo) / z_span if z_span > 0 else 0.0)
    order = np.argsort(key, kind="stable")
    counts = np.bincount(flat)
    occupied = np.flatnonzero(counts)
    n = counts[occupied]
    starts = (np.cumsum(counts) - counts)[occupied]
    top = z[order[starts + np.maximum(n - 2, 0)]]
    sx = np.bincount(flat, weights=xy[:, 0])[occupied] / n
    sy = np.bincount(flat, weights=xy[:, 1])[occupied] / n
    cell = np.column_stack([occupied % grid.nx + grid.i0, occupied // grid.nx + grid.j0])
    rank = np.zeros(counts.size, dtype=np.intp)
    rank[occupied] = np.arange(occupied.size)
    return _CellTops(np.column_stack([sx, sy]), top, n, cell, rank[flat])


def _best_cell(tops: _CellTops, min_support: int) -> int:
    support = min(min_support, int(tops.count.max()))
    return int(np.argmax(np.where(tops.count >= support, tops.top_m, -np.inf)))


def _height_from(tops: _CellTops, min_support: int) -> tuple[float, tuple[float, float]]:
    best = _best_cell(tops, min_support)
    return float(tops.top_m[best]), (float(tops.xy[best, 0]), float(tops.xy[best, 1]))


def _height_se(points_m: NDArray[np.float64], tops: _CellTops, best: int) -> float:
    """Standard error of H from the points of the cells around the highest one (one frame).

    The points of the 3x3 height cells around the highest cell (15 mm across) are fitted with
    a quadratic surface (the dough's top is smooth on that scale); the spread of the residuals,
    clipped at ``SE_CLIP`` robust sigmas, is the depth noise there, ``sigma``. H is the
    second-highest point of its cell, so it moves with that noise: its standard error is
    ``SE_GAIN * sigma`` (``SE_GAIN`` measured on independent noisy frames of one dough, see
    ``benchmarks/bench_fusion.py``). NaN when the cells hold too few points to fit.
    """
    near = np.all(np.abs(tops.cell[tops.of_point] - tops.cell[best]) <= 1, axis=1)
    return _se_of(points_m[near], (float(tops.xy[best, 0]), float(tops.xy[best, 1])))


def _se_of(p: NDArray[np.float64], centre_xy_m: tuple[float, float]) -> float:
    """``_height_se`` of the points ``p`` around the highest cell, whose mean xy is given."""
    if p.shape[0] < SE_MIN_POINTS:
        return float("nan")
    x = p[:, 0] - centre_xy_m[0]
    y = p[:, 1] - centre_xy_m[1]
    A = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])
    try:  # the normal equations: a 6x6 solve is several times cheaper than lstsq's SVD here
        coef = np.linalg.solve(A.T @ A, A.T @ p[:, 2])
    except np.linalg.LinAlgError:  # the points lie on a line: no surface to fit
        return float("nan")
    r = p[:, 2] - A @ coef
    robust = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    kept = r[np.abs(r) <= SE_CLIP * robust] if robust > 0 else r
    dof = kept.size - A.shape[1]
    if dof < 3:
        return float("nan")
    return SE_GAIN * float(np.sqrt(np.sum(kept * kept) / dof))


def robust_height(
    points_m: NDArray[np.float64],
    cell_m: float = HEIGHT_CELL_M,
    min_support: int = MIN_CELL_SUPPORT,
) -> tuple[float, tuple[float, float]]:
    """Robust maximum height and where it is (see the module docstring).

    Args:
        points_m: (N, 3) board-frame points, z = height above the board.
        cell_m: cell size.
        min_support: points a cell needs; lowered to the fullest cell's count when no cell has
            that many (a tiny cloud still gets a height).

    Returns:
        ``(height_m, (x, y))``: the highest cell's second-highest height and its points' mean xy.
    """
    return _height_from(_cell_tops(np.asarray(points_m, dtype=float), cell_m), min_support)


def _hidden_dough(
    seen: NDArray[np.bool_],
    grid: _Grid,
    tops: _CellTops,
    viewpoint_m: tuple[float, float, float],
    margin_m: float,
) -> NDArray[np.bool_]:
    """Cells of the dough's shadow that the hidden far flank probably covers.

    Each supported height cell's top P casts a ray from the camera down to the board at q;
    everything along P -> q outside the seen footprint is hidden. Where the ray leaves the seen
    footprint (X), the dough goes on under it to an edge between X and q. For a flank shaped
    like an elliptic arc, tangent to the ray at X, the edge lies at sin(phi) / (1 + sin(phi))
    of the way, phi the arc angle there: below 1/2, about 0.47 for a dough ball seen at 45-50
    degrees. So the first ``HIDDEN_FILL`` of X -> q counts as dough.
    """
    cam = np.asarray(viewpoint_m, dtype=float)
    cast = (tops.count >= 2) & (tops.top_m < cam[2] - 1e-3)
    p, z = tops.xy[cast], tops.top_m[cast]
    out = np.zeros_like(seen)
    if p.shape[0] == 0:
        return out
    q = cam[:2] + (p - cam[:2]) * (cam[2] / (cam[2] - z))[:, None]
    # A shadow longer than the grid's margin (a top close to the camera's height) is clipped.
    run = q - p
    norm = np.linalg.norm(run, axis=1)
    q = p + run * np.minimum(1.0, margin_m / np.maximum(norm, 1e-12))[:, None]
    length = float(np.max(np.minimum(norm, margin_m)))
    n_steps = int(np.ceil(length / (grid.cell_m / 2.0))) + 1
    frac = np.linspace(0.0, 1.0, n_steps + 1)[1:]
    samples = (p[None] + frac[:, None, None] * (q - p)[None]).reshape(-1, 2)
    flat = grid.flat(samples)
    inside = (flat >= 0) & (flat < seen.size)
    flat = np.where(inside, flat, 0)
    in_seen = (seen.ravel()[flat] & inside).reshape(n_steps, -1)
    any_seen = in_seen.any(axis=0)
    last = np.where(any_seen, n_steps - 1 - np.argmax(in_seen[::-1], axis=0), -1)
    f_exit = np.where(last >= 0, frac[np.maximum(last, 0)], 0.0)
    idx = np.arange(n_steps)[:, None]
    dough = (idx > last) & (frac[:, None] <= f_exit + HIDDEN_FILL * (1.0 - f_exit))
    dough = dough.ravel() & inside
    out.ravel()[flat[dough]] = True
    return out


def _footprint(
    xy: NDArray[np.float64],
    cell_m: float,
    viewpoint_m: tuple[float, float, float] | None,
    tops: _CellTops | None,
) -> NDArray[np.float64]:
    # Pad so the closing does not eat cells on the grid's border; the margin also leaves room
    # for the hidden flank behind the seen footprint.
    margin_m = 0.0 if viewpoint_m is None or tops is None else SHADOW_MARGIN_M
    lo = xy.min(axis=0) - margin_m - cell_m
    hi = xy.max(axis=0) + margin_m + cell_m
    grid = _Grid.covering(np.vstack([lo, hi]), cell_m)
    occupied = grid.mask(xy)
    seen = _solid(occupied)
    if viewpoint_m is None or tops is None:
        return grid.centers(seen)
    completed = seen | _hidden_dough(seen, grid, tops, viewpoint_m, margin_m)
    return grid.centers(_solid(completed))


def footprint(
    points_m: NDArray[np.float64],
    viewpoint_m: tuple[float, float, float] | None = None,
    cell_m: float = FOOTPRINT_CELL_M,
) -> NDArray[np.float64]:
    """Centres of the dough's footprint cells (see the module docstring).

    Args:
        points_m: (N, 3) board-frame points, z = height above the board.
        viewpoint_m: the camera centre in the same coordinates; None skips the completion of
            the part the dough hides.
        cell_m: cell size.

    Returns:
        (K, 2) board xy of the cell centres, one per cell whatever its point count.
    """
    pts = np.asarray(points_m, dtype=float)
    tops = _cell_tops(pts, HEIGHT_CELL_M) if viewpoint_m is not None else None
    return _footprint(pts[:, :2], cell_m, viewpoint_m, tops)


def measure(cloud: DoughCloud, *, standard_error: bool = True) -> DoughState:
    """Measure the dough: height, highest point, footprint centroid, spine axis.

    Compiled loops (``pinsa.perception.measure_kernels``, numba; imported on the first call)
    give bit for bit the state of ``measure_reference``, the numpy code they replace, which
    runs instead inside ``pinsa.dough.grid.reference_kernels()`` (or with
    ``PINSA_REFERENCE_KERNELS=1``) and for the clouds the kernels leave to it (a non-finite
    coordinate or viewpoint, a cloud spread over more than ``MAX_CELLS`` cells).

    Args:
        cloud: the segmented dough (board frame, z above the board).
        standard_error: estimate H's standard error (False: NaN, a sixth of the time saved,
            for a perception that takes H at its word: ``pinsa.perception.field``).

    Returns:
        The dough state (see the module docstring for how each value is made robust).

    Raises:
        InputError: the cloud's points are not an (N, 3) float array.
        PerceptionError: the cloud is empty.

    Example:
        >>> from pinsa.types import Plane
        >>> g = np.linspace(-0.05, 0.05, 41)
        >>> X, Y = np.meshgrid(g, g / 2)
        >>> pts = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, 0.03)])
        >>> s = measure(DoughCloud(pts, Plane((0.0, 0.0, 1.0), 0.0), pts.shape[0]))
        >>> round(s.height_m, 3), s.axis_xy
        (0.03, (1.0, 0.0))
    """
    pts = _points(cloud)
    fields = None if reference_kernels_on() else _compiled(pts, cloud.viewpoint_m, standard_error)
    if fields is None:
        fields = _reference(pts, cloud.viewpoint_m, standard_error)
    return _state(cloud, pts, fields)


def measure_reference(cloud: DoughCloud, *, standard_error: bool = True) -> DoughState:
    """``measure`` in numpy: the definition its compiled loops are held to, bit for bit."""
    pts = _points(cloud)
    return _state(cloud, pts, _reference(pts, cloud.viewpoint_m, standard_error))


#: What ``measure`` computes: H, the highest point, the centroid, the axis, H's standard error.
_Fields = tuple[float, tuple[float, float], tuple[float, float], tuple[float, float], float]


def _points(cloud: DoughCloud) -> NDArray[np.float64]:
    pts = np.asarray(cloud.points_m)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.issubdtype(pts.dtype, np.floating):
        raise InputError(f"measure: cloud.points_m must be an (N, 3) float array, got {pts.shape}")
    if pts.shape[0] == 0:
        raise PerceptionError("measure: the dough cloud is empty")
    return pts.astype(np.float64, copy=False)


def _state(cloud: DoughCloud, pts: NDArray[np.float64], fields: _Fields) -> DoughState:
    height_m, highest, centroid, axis, se_m = fields
    return DoughState(
        height_m=height_m,
        highest_xy_m=highest,
        centroid_xy_m=centroid,
        axis_xy=axis,
        n_points=int(pts.shape[0]),
        cloud=cloud,
        height_se_m=se_m,
    )


def _reference(
    pts: NDArray[np.float64],
    viewpoint_m: tuple[float, float, float] | None,
    standard_error: bool,
) -> _Fields:
    tops = _cell_tops(pts, HEIGHT_CELL_M)
    best = _best_cell(tops, MIN_CELL_SUPPORT)
    height_m = float(tops.top_m[best])
    highest = (float(tops.xy[best, 0]), float(tops.xy[best, 1]))
    centroid, axis = principal_axis(_footprint(pts[:, :2], FOOTPRINT_CELL_M, viewpoint_m, tops))
    se_m = _height_se(pts, tops, best) if standard_error else float("nan")
    return height_m, highest, centroid, axis, se_m


def _compiled(
    pts: NDArray[np.float64],
    viewpoint_m: tuple[float, float, float] | None,
    standard_error: bool,
) -> _Fields | None:
    """``_reference``'s fields from the compiled kernels; None where they leave it the cloud."""
    import pinsa.dough.grid_kernels as grid_kernels
    import pinsa.perception.measure_kernels as mk

    view = None
    if viewpoint_m is not None:
        view = (float(viewpoint_m[0]), float(viewpoint_m[1]), float(viewpoint_m[2]))
        if not all(math.isfinite(v) and abs(v) < 1e3 for v in view):  # a camera within 1 km
            return None
    pts = np.ascontiguousarray(pts)
    ok, xy, top_m, count, cell, of_point = mk.cell_tops(pts, HEIGHT_CELL_M, MAX_CELLS)
    if not ok:
        return None
    best = int(mk.best_cell(top_m, count, MIN_CELL_SUPPORT))
    margin_m = 0.0 if view is None else SHADOW_MARGIN_M
    ok, i0, j0, occupied = mk.footprint_grid(pts, FOOTPRINT_CELL_M, margin_m, MAX_CELLS)
    if not ok:
        return None
    dough = grid_kernels.solid(occupied)
    if view is not None:
        dough = grid_kernels.solid(
            mk.with_hidden_dough(
                dough, i0, j0, FOOTPRINT_CELL_M, xy, top_m, count, view, margin_m, HIDDEN_FILL
            )
        )
    mean_x, mean_y, offsets = mk.centred_cells(dough, i0, j0, FOOTPRINT_CELL_M)
    centroid, axis = principal_axis_about((mean_x, mean_y), offsets)
    highest = (float(xy[best, 0]), float(xy[best, 1]))
    se_m = float("nan")
    if standard_error:
        se_m = _se_of(mk.near_points(pts, cell, of_point, best), highest)
    return float(top_m[best]), highest, centroid, axis, se_m
