"""Plasto-elastic dough height field pressed by a hand-shaped end-effector (DESIGN.md 4).

The dough is a height field ``h[i, j] >= 0`` on the board: row ``i`` is the y index, column ``j``
the x index, cell centres at ``x_m[j] = xmin + (j + 0.5) * cell_m`` and ``y_m[i]`` likewise (board
frame, metres; board surface z = 0). One press (``Dough.press``):

1. The hand's lower surface ``S(u, v)`` (``pinsa.dough.hand``; u along the fingers = the press yaw,
   TCP at the middle fingertip, the hand tilted so the palm is higher) comes down vertically until
   the TCP touches the board at the press point, so a taller dough meets more of the hand.
2. Cells with ``h > S`` (the contact patch) are compressed to ``S + e (h - S)``; ``e`` is the
   elastic spring-back.
3. The displaced volume flows out to rings ``ring_width_m`` wide around the patch, nearest ring
   first, out to ``flow_width_m`` (it may spill onto empty board: the dough spreads). Within a ring
   the cells nearest the patch and those along the hand (``axial_flow``: the gap under the tilted
   hand opens towards the palm, so squeezed dough runs along the fingers more than across them)
   take more. A cell rises by at most ``bulge_m`` (less across the hand), never above the height
   its nearest contact cell had before the press less ``source_slope`` times the distance (a
   press makes bulges, not new peaks or flat plateaus), and never into the hand. What does not
   fit moves on to the next ring; what fits nowhere (rare) is spread over the worked zone.
4. Plastic flow: a slope-limited relaxation (yield slope ``max_slope``) runs ``relax_iterations``
   sweeps over the worked zone (within ``flow_width_m`` of the patch; elsewhere the yield stress
   is not exceeded): wherever neighbours differ by more than ``max_slope * cell_m`` a share of the
   excess flows downhill. It moves volume between cells of the zone only, so the total is
   conserved to rounding.

Everything outside the window reported in ``PressEffect.window`` is left exactly as it was. No
volume ever leaves the grid: a press that would put dough on the grid's outermost cells raises
``InputError`` and leaves the dough unchanged.

The press below, in NumPy and SciPy, is the definition (``Dough.press(..., reference=True)``).
By default the same arithmetic runs compiled (``pinsa.dough.heightfield_kernels``, numba): the
same field bit for bit and the same ``PressEffect``, ~4x faster (``benchmarks/bench_press.py``);
inside ``pinsa.dough.grid.reference_kernels()``, or with ``PINSA_REFERENCE_KERNELS=1``, every
press, relaxation and contact look-up here runs its reference. ``press_batch`` presses many
candidates on copies of one dough in one call, for planners.

Assumptions, stated: the dough is a single-valued height field (no overhangs, no sticking to the
hand); the hand is rigid and comes straight down; the flow rules of steps 3-4 are a cheap stand-in
for squeeze flow of a yield-stress material, not a continuum solve. The bias along the hand
(``axial_flow``) is a modelling choice that keeps the dough oblong as the paper observes; with
``axial_flow = 0`` Greedy rounds it off (footprint aspect ~1.05 instead of ~1.3).

Calibration (``pinsa.dough.calibration``, ``python benchmarks/bench_dough.py``; 30 seeds):
ground-truth Greedy (pressing the
highest cell, yaw along the principal axis) needs 27 +- 4 presses, 20 to 39 (paper: 30), to bring
the height to 2.5 cm; the final dough covers ~340 cm^2 with a footprint aspect ~1.3. Over 800
presses on random doughs, the affected area and the mean drop correlate with the initial height at
the press point with r ~0.45 and ~0.77 (paper Fig. 3: 0.73 and 0.58).

``h_m`` has the layout of a MuJoCo ``hfield``'s data (row-major, row 0 at -y, column 0 at -x),
which the simulated scene (``pinsa.sim.scene``) relies on; the model itself knows nothing of it.

Example:
    >>> import numpy as np
    >>> dough = Dough.random(DoughParams(), np.random.default_rng(0))
    >>> v0 = dough.volume_m3()
    >>> effect = dough.press(dough.highest_xy_m(), press_yaw_rad(dough, dough.highest_xy_m()))
    >>> effect.contact_area_m2 > 0 and abs(dough.volume_m3() - v0) < 1e-12
    True
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from pinsa import geometry
from pinsa.dough.grid import bin_heights, reference_kernels_on
from pinsa.dough.hand import HandParams, HandProfile, hand_profile
from pinsa.dough.params import DoughParams
from pinsa.errors import InputError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PressEffect:
    """What one press did.

    Attributes:
        xy_m: press point (TCP at the bottom of the press), board frame.
        yaw_rad: hand yaw (``pinsa.types``: fingers along +u = (cos yaw, sin yaw)).
        initial_height_m: dough height at the press point before the press (bilinear).
        contact_area_m2: area of the cells the hand compressed.
        displaced_volume_m3: dough volume pushed out of the contact patch.
        window: (i0, i1, j0, j1) half-open row/column bounds of every cell the press may have
            changed; all cells outside are bit-for-bit unchanged. (0, 0, 0, 0) when the hand
            missed the dough.
    """

    xy_m: tuple[float, float]
    yaw_rad: float
    initial_height_m: float
    contact_area_m2: float
    displaced_volume_m3: float
    window: tuple[int, int, int, int]


def relax(
    h_m: Array,
    max_step_m: float,
    rate: float,
    iterations: int,
    mobile: NDArray[np.bool_] | None = None,
    tol_m: float = 1e-7,
    reference: bool = False,
) -> int:
    """Slope-limited plastic flow on a height field, in place, with closed borders.

    Each sweep lets ``rate`` of every excess ``|h_a - h_b| - max_step_m`` between 4-neighbours
    flow from the higher to the lower cell (first along x, then along y). Volume is moved, never
    created; with ``rate <= 0.5`` no cell goes negative.

    Args:
        h_m: (ny, nx) heights, modified in place.
        max_step_m: largest height step allowed between neighbour cells (``max_slope * cell_m``).
        rate: share of the excess moved per sweep, in (0, 0.5].
        iterations: most sweeps.
        mobile: (ny, nx) cells that may flow; an edge flows only when both its cells are mobile.
            None: all.
        tol_m: stop once no excess exceeds this.
        reference: run the NumPy sweeps below instead of their compiled twin
            (``pinsa.dough.heightfield_kernels.relax_in_place``, the same floats).

    Returns:
        The sweeps done (fewer than ``iterations`` once no excess above ``tol_m`` is left).
    """
    if not (reference or reference_kernels_on()):
        use = mobile is not None
        # the kernel's loops vectorize on contiguous rows; a view (a dough's bounding box) is
        # swept in a contiguous copy, three times faster than in place
        work = h_m if h_m.flags.c_contiguous else np.ascontiguousarray(h_m)
        done = _kernels().relax_in_place(
            work,
            float(max_step_m),
            float(rate),
            int(iterations),
            np.ascontiguousarray(mobile) if use else _NO_MASK,
            use,
            float(tol_m),
        )
        if work is not h_m:
            h_m[...] = work
        return int(done)
    ny, nx = h_m.shape
    if iterations <= 0 or ny < 2 or nx < 2:
        return 0
    if mobile is None:
        kx = np.full((ny, nx - 1), rate)
        ky = np.full((ny - 1, nx), rate)
    else:
        kx = (mobile[:, 1:] & mobile[:, :-1]) * rate
        ky = (mobile[1:, :] & mobile[:-1, :]) * rate
    # Preallocated buffers: at a few thousand cells, allocation costs as much as the arithmetic.
    gx, tx = np.empty((ny, nx - 1)), np.empty((ny, nx - 1))
    gy, ty = np.empty((ny - 1, nx)), np.empty((ny - 1, nx))
    lo, hi = -max_step_m, max_step_m
    for it in range(iterations):
        for g, t, k, a, b in (
            (gx, tx, kx, h_m[:, 1:], h_m[:, :-1]),
            (gy, ty, ky, h_m[1:, :], h_m[:-1, :]),
        ):
            np.subtract(a, b, out=g)
            np.maximum(g, lo, out=t)
            np.minimum(t, hi, out=t)
            np.subtract(g, t, out=g)  # the excess over the allowed step, signed
            np.multiply(g, k, out=g)
            a -= g
            b += g
        if it % 4 == 3 and max(-gx.min(), gx.max(), -gy.min(), gy.max()) <= tol_m * rate:
            return it + 1
    return iterations


#: A press a kilometre off the board (yaw 0): it misses every grid.
_NOWHERE = (1000.0, 1000.0, 1.0, 0.0, 0.0)
#: ``relax``'s compiled path reads a mask only when given one.
_NO_MASK = np.ones((1, 1), dtype=np.bool_)


def _kernels() -> ModuleType:
    """The compiled kernels, imported on first use: numba costs ~0.5 s to import."""
    import pinsa.dough.heightfield_kernels as kernels

    return kernels


@functools.lru_cache(maxsize=64)
def _material_vector(p: DoughParams) -> Array:
    """The press's material values as ``heightfield_kernels.press_in_place`` takes them.

    Each is computed as the reference press computes it, so the kernel sees the same floats.
    """
    cell = p.cell_m
    ring_cells = p.ring_width_m / cell
    flow_cells = p.flow_width_m / cell
    v = np.array(
        [
            cell,
            p.spring_back,
            ring_cells,
            flow_cells,
            math.ceil(flow_cells / ring_cells - 1e-9),
            math.ceil(flow_cells) + 1,
            p.source_slope * cell,
            p.axial_flow,
            p.bulge_m,
            p.max_slope * cell,
            p.relax_rate,
        ]
    )
    v.setflags(write=False)
    return v


@functools.lru_cache(maxsize=16)
def _hand_vector(prof: HandProfile) -> Array:
    """The hand profile's grid as ``heightfield_kernels.press_in_place`` takes it."""
    v = np.array([prof.u0_m, prof.v0_m, 1.0 / prof.res_m, *prof.extent_m])
    v.setflags(write=False)
    return v


def _cell_range(
    lo_m: float, hi_m: float, origin_m: float, cell_m: float, n: int
) -> tuple[int, int]:
    """Half-open index range of the cells whose centres lie in [lo_m, hi_m], clipped to [0, n)."""
    a = math.ceil((lo_m - origin_m) / cell_m - 0.5)
    b = math.floor((hi_m - origin_m) / cell_m - 0.5) + 1
    return max(a, 0), min(b, n)


class Dough:
    """The mutable dough state: a height field on the board and the press that changes it.

    Attributes:
        h_m: (ny, nx) float64 heights; row = y index, column = x index.
        params: the grid and material it was made with.
        hand: the hand that presses it.
    """

    def __init__(
        self, h_m: ArrayLike, params: DoughParams | None = None, hand: HandParams | None = None
    ) -> None:
        """Wrap a height field.

        Args:
            h_m: (ny, nx) heights matching ``params.grid_shape()``, finite and >= 0.
            params: grid and material; the defaults when None.
            hand: the hand that presses it; the default hand when None.

        Raises:
            InputError: wrong shape, NaN or negative heights.
        """
        self.params = params if params is not None else DoughParams()
        self.hand = hand if hand is not None else HandParams()
        h = np.array(h_m, dtype=np.float64)
        shape = self.params.grid_shape()
        if h.shape != shape:
            raise InputError(f"Dough: height field has shape {h.shape}, the grid needs {shape}")
        if not np.all(np.isfinite(h)) or (h < 0).any():
            raise InputError("Dough: heights must be finite and >= 0")
        self.h_m: Array = h
        x0, _, y0, _ = self.params.grid_extent_m
        c = self.params.cell_m
        self.x_m: Array = x0 + (np.arange(shape[1], dtype=np.float64) + 0.5) * c
        self.y_m: Array = y0 + (np.arange(shape[0], dtype=np.float64) + 0.5) * c
        self._hand: HandProfile = hand_profile(self.hand)

    @property
    def cell_m(self) -> float:
        """Grid cell size."""
        return self.params.cell_m

    @classmethod
    def from_cloud(
        cls, points_m: ArrayLike, params: DoughParams | None = None, hand: HandParams | None = None
    ) -> Dough:
        """A dough model of a measured cloud: its height map on the model's own grid.

        The cloud's mean-height map (``bin_heights``) is median-filtered (3x3) so that single-cell
        depth noise is not taken for real peaks, and the grid's border is cleared, as ``Dough``
        needs room.

        Args:
            points_m: (N, 3) board-frame dough points, z above the board (a segmented cloud).
            params: the model's grid and material (defaults when None).
            hand: the hand (the default hand when None).

        Raises:
            InputError: the grid of ``params`` is not square and centred on the board origin, or
                the points are not an (N, 3) array.
        """
        p = params if params is not None else DoughParams()
        x0, x1, y0, y1 = p.grid_extent_m
        ny, nx = p.grid_shape()
        if nx != ny or abs((x0 + x1) / 2) > 1e-12 or abs((y0 + y1) / 2) > 1e-12:
            raise InputError("a dough model of a cloud needs a square grid centred on the board")
        pts = np.asarray(points_m)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.issubdtype(pts.dtype, np.number):
            raise InputError(f"Dough.from_cloud: points must be (N, 3), got shape {pts.shape}")
        hm = bin_heights(pts.astype(np.float64, copy=False), (0.0, 0.0), nx, p.cell_m)
        hm = ndimage.median_filter(hm, size=3, mode="constant")
        hm[[0, -1], :] = 0.0
        hm[:, [0, -1]] = 0.0
        return cls(hm, p, hand)

    @classmethod
    def random(
        cls, params: DoughParams, rng: np.random.Generator, hand: HandParams | None = None
    ) -> Dough:
        """A fresh dough: an oblong dome with smooth lumps at a random position and yaw.

        The dome is ``peak * (1 - r^2)^p`` over an ellipse, plus Gaussian lumps that fade towards
        the rim, scaled so its top is the drawn peak, then settled to ``max_slope``.

        Args:
            params: ranges for the dome and the material.
            rng: the episode's generator (the only source of randomness).
            hand: the hand that will press it (the default hand when None).

        Returns:
            The new dough.
        """
        p = params
        ny, nx = p.grid_shape()
        a = rng.uniform(*p.semi_major_m)
        b = rng.uniform(*p.semi_minor_m)
        peak = rng.uniform(*p.peak_m)
        rad = p.offset_radius_m * math.sqrt(rng.uniform())
        phi = rng.uniform(0.0, 2.0 * math.pi)
        cx, cy = rad * math.cos(phi), rad * math.sin(phi)
        yaw = rng.uniform(0.0, math.pi)
        lumps = [
            (
                math.sqrt(rng.uniform()) * 0.8,
                rng.uniform(0.0, 2.0 * math.pi),
                rng.uniform(-p.lump_amplitude_m, p.lump_amplitude_m),
                rng.uniform(*p.lump_sigma_m),
            )
            for _ in range(p.lump_count)
        ]
        x0, _, y0, _ = p.grid_extent_m
        x = x0 + (np.arange(nx) + 0.5) * p.cell_m
        y = y0 + (np.arange(ny) + 0.5) * p.cell_m
        X, Y = np.meshgrid(x - cx, y - cy)
        c, s = math.cos(yaw), math.sin(yaw)
        U, V = c * X + s * Y, -s * X + c * Y
        base = np.clip(1.0 - (U / a) ** 2 - (V / b) ** 2, 0.0, None) ** p.dome_exponent
        bumps = np.zeros_like(base)
        for r, ang, amp, sig in lumps:
            lu, lv = a * r * math.cos(ang), b * r * math.sin(ang)
            bumps += amp * np.exp(-((U - lu) ** 2 + (V - lv) ** 2) / (2.0 * sig * sig))
        h = np.clip(peak * base + np.sqrt(base) * bumps, 0.0, None)
        h *= peak / h.max()
        rows = np.flatnonzero(h.any(axis=1))
        cols = np.flatnonzero(h.any(axis=0))
        m = math.ceil(0.02 / p.cell_m)  # room for the rim to settle outwards
        i0, i1 = max(rows[0] - m, 1), min(rows[-1] + 1 + m, ny - 1)
        j0, j1 = max(cols[0] - m, 1), min(cols[-1] + 1 + m, nx - 1)
        sub = h[i0:i1, j0:j1]
        relax(sub, p.max_slope * p.cell_m, p.relax_rate, p.initial_relax_iterations)
        return cls(h, p, hand)

    def copy(self) -> Dough:
        """An independent copy."""
        return Dough(self.h_m, self.params, self.hand)

    def _adopt(self, h_m: Array) -> Dough:
        """A plain dough on this one's grid holding ``h_m`` itself (not a copy), unchecked.

        For fields a press made from this dough's (finite, >= 0 by construction); the cell
        centres and the hand's profile are shared, as neither is ever written.
        """
        new = Dough.__new__(Dough)
        new.params = self.params
        new.hand = self.hand
        new.h_m = h_m
        new.x_m = self.x_m
        new.y_m = self.y_m
        new._hand = self._hand
        return new

    def volume_m3(self) -> float:
        """Total dough volume."""
        return float(self.h_m.sum()) * self.cell_m * self.cell_m

    def height_m(self) -> float:
        """The dough height H: the highest cell."""
        return float(self.h_m.max())

    def highest_xy_m(self) -> tuple[float, float]:
        """Board-frame xy of the highest cell's centre (the first in row-major order on ties)."""
        i, j = np.unravel_index(int(np.argmax(self.h_m)), self.h_m.shape)
        return float(self.x_m[j]), float(self.y_m[i])

    def sample_height_m(self, x_m: ArrayLike, y_m: ArrayLike) -> Array:
        """Bilinear height between cell centres; 0 beyond the grid.

        Args:
            x_m: board-frame x, any shape.
            y_m: board-frame y, broadcastable with ``x_m``.

        Returns:
            Heights, the broadcast shape of the inputs (a 0-d array for scalars).
        """
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        ny, nx = self.h_m.shape
        # Fractional index among cell centres, with one ring of zero cells around the grid.
        fx = np.clip((x - self.x_m[0]) / self.cell_m, -1.0, float(nx))
        fy = np.clip((y - self.y_m[0]) / self.cell_m, -1.0, float(ny))
        j = np.minimum(np.floor(fx).astype(np.intp), nx - 1)
        i = np.minimum(np.floor(fy).astype(np.intp), ny - 1)
        tx, ty = fx - j, fy - i

        def at(ii: NDArray[np.intp], jj: NDArray[np.intp]) -> Array:
            ok = (ii >= 0) & (ii < ny) & (jj >= 0) & (jj < nx)
            return np.where(ok, self.h_m[np.clip(ii, 0, ny - 1), np.clip(jj, 0, nx - 1)], 0.0)

        return np.asarray(
            at(i, j) * (1 - tx) * (1 - ty)
            + at(i, j + 1) * tx * (1 - ty)
            + at(i + 1, j) * (1 - tx) * ty
            + at(i + 1, j + 1) * tx * ty
        )

    def hand_surface_m(self, xy_m: tuple[float, float], yaw_rad: float) -> Array:
        """The hand's lower surface over the whole grid at the bottom of a press (inf off the hand).

        For drawing and checks; ``press`` evaluates it on a local window only.
        """
        return self._hand_window(xy_m, yaw_rad, (0, self.h_m.shape[0], 0, self.h_m.shape[1]))

    def contact_patch(
        self,
        h_m: Array,
        xy_m: tuple[float, float],
        yaw_rad: float,
        lift_m: float = 0.0,
        reference: bool = False,
    ) -> tuple[NDArray[np.bool_], NDArray[np.intp], NDArray[np.intp]]:
        """The cells of ``h_m`` above the hand's lower surface at the bottom of a press.

        Args:
            h_m: heights on this dough's grid (the dough before a press, say).
            xy_m: the TCP's board-frame xy.
            yaw_rad: the fingers' yaw.
            lift_m: the hand stops this far above the board.
            reference: compare with ``hand_surface_m`` over the whole grid in NumPy instead
                of looking the hand up in its box only, compiled (the same cells).

        Returns:
            (mask, rows, cols): ``h_m > hand_surface_m(xy_m, yaw_rad) + lift_m``, and its
            cells in row-major order (``np.nonzero``'s).
        """
        if reference or reference_kernels_on():
            mask = np.asarray(h_m > self.hand_surface_m(xy_m, yaw_rad) + lift_m)
            rows, cols = np.nonzero(mask)
            return mask, rows, cols
        yaw = float(yaw_rad)
        press = np.array([float(xy_m[0]), float(xy_m[1]), math.cos(yaw), math.sin(yaw), lift_m])
        mask, rows, cols = _kernels().contact_patch(
            np.ascontiguousarray(h_m, dtype=np.float64),
            self.x_m,
            self.y_m,
            self._hand.s_m,
            _hand_vector(self._hand),
            press,
            self.cell_m,
        )
        return mask, rows, cols

    def initial_height_m(self, xy_m: tuple[float, float], reference: bool = False) -> float:
        """``sample_height_m`` at one point, as a press reads it (compiled unless ``reference``)."""
        x, y = float(xy_m[0]), float(xy_m[1])
        if reference or reference_kernels_on() or not (math.isfinite(x) and math.isfinite(y)):
            return float(self.sample_height_m(x, y))  # (the kernel indexes by the point)
        return float(
            _kernels().sample_height(self.h_m, self.x_m[0], self.y_m[0], self.cell_m, x, y)
        )

    def _hand_window(
        self, xy_m: tuple[float, float], yaw_rad: float, win: tuple[int, int, int, int]
    ) -> Array:
        i0, i1, j0, j1 = win
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        dx = self.x_m[j0:j1] - xy_m[0]
        dy = self.y_m[i0:i1, None] - xy_m[1]
        return self._hand.lookup(c * dx + s * dy, c * dy - s * dx)

    def _hand_bounds(self, xy_m: tuple[float, float], yaw_rad: float) -> tuple[int, int, int, int]:
        """Cells the hand can cover: its profile box rotated by yaw, clipped to the grid."""
        u0, u1, v0, v1 = self._hand.extent_m
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        us = np.array([u0, u1, u1, u0])
        vs = np.array([v0, v0, v1, v1])
        xs = xy_m[0] + c * us - s * vs
        ys = xy_m[1] + s * us + c * vs
        ny, nx = self.h_m.shape
        cell = self.cell_m
        j0, j1 = _cell_range(xs.min(), xs.max(), self.x_m[0] - 0.5 * cell, cell, nx)
        i0, i1 = _cell_range(ys.min(), ys.max(), self.y_m[0] - 0.5 * cell, cell, ny)
        return i0, i1, j0, j1

    def press(
        self,
        xy_m: tuple[float, float] | ArrayLike,
        yaw_rad: float,
        lift_m: float = 0.0,
        reference: bool = False,
    ) -> PressEffect:
        """Press the hand down until the TCP touches the board at ``xy_m``, then lift it.

        Args:
            xy_m: board-frame xy of the TCP (middle fingertip).
            yaw_rad: direction the fingers point, about board z.
            lift_m: the TCP stops this far above the board instead (a force-limited press on
                a stiff dough; ``pinsa.dough.world``); 0: it touches the board.
            reference: press with the NumPy reference (the model's definition, ~1 ms) instead
                of its compiled twin (``pinsa.dough.heightfield_kernels``: the same field bit
                for bit and the same effect, ~4 times faster: ``benchmarks/bench_press.py``);
                inside ``pinsa.dough.grid.reference_kernels()`` (or with
                ``PINSA_REFERENCE_KERNELS=1``) always.

        Returns:
            What the press did (see ``PressEffect``).

        Raises:
            InputError: a non-finite press, or one that would push dough onto the grid's edge
                (the dough is left unchanged).
        """
        x, y = (float(v) for v in np.asarray(xy_m, dtype=float).reshape(2))
        yaw = float(yaw_rad)
        lift_m = float(lift_m)
        if not all(math.isfinite(v) for v in (x, y, yaw, lift_m)) or lift_m < 0.0:
            raise InputError(f"Dough.press: non-finite press ({x}, {y}) yaw {yaw} lift {lift_m}")
        if reference or reference_kernels_on():
            return self._press_reference(x, y, yaw, lift_m)
        status, h0, n_contact, displaced, r0, r1, c0, c1 = _kernels().press_in_place(
            self.h_m,
            self.x_m,
            self.y_m,
            self._hand.s_m,
            _hand_vector(self._hand),
            np.array([x, y, math.cos(yaw), math.sin(yaw), lift_m]),
            _material_vector(self.params),
            self.params.relax_iterations,
        )
        return self._effect(x, y, yaw, status, h0, n_contact, displaced, (r0, r1, c0, c1))

    def _effect(
        self,
        x: float,
        y: float,
        yaw: float,
        status: int,
        h0: float,
        n_contact: int,
        displaced: float,
        window: tuple[int, int, int, int],
    ) -> PressEffect:
        """The ``PressEffect`` of a compiled press (raising where the reference raises)."""
        cell = self.params.cell_m
        if status == _kernels().OFF_GRID:
            raise InputError(
                f"Dough.press at ({x:.3f}, {y:.3f}) m would push dough off the simulation grid "
                f"{self.params.grid_extent_m}; enlarge [dough] grid_extent_m"
            )
        if status == _kernels().MISSED:
            return PressEffect((x, y), yaw, float(h0), 0.0, 0.0, (0, 0, 0, 0))
        return PressEffect(
            xy_m=(x, y),
            yaw_rad=yaw,
            initial_height_m=float(h0),
            contact_area_m2=float(n_contact) * cell * cell,
            displaced_volume_m3=float(displaced) * cell * cell,
            window=(int(window[0]), int(window[1]), int(window[2]), int(window[3])),
        )

    def _press_reference(self, x: float, y: float, yaw: float, lift_m: float) -> PressEffect:
        """The press in NumPy and SciPy: the definition the compiled press is checked against."""
        p = self.params
        cell = p.cell_m
        h0 = float(self.sample_height_m(x, y))
        win = self._hand_bounds((x, y), yaw)
        i0, i1, j0, j1 = win
        none = PressEffect((x, y), yaw, h0, 0.0, 0.0, (0, 0, 0, 0))
        if i0 >= i1 or j0 >= j1:
            return none
        hw = self.h_m[i0:i1, j0:j1]
        sw = self._hand_window((x, y), yaw, win)
        if lift_m:
            sw = sw + lift_m
        contact_w = hw > sw
        rows = np.flatnonzero(contact_w.any(axis=1))
        if rows.size == 0:
            return none
        cols = np.flatnonzero(contact_w.any(axis=0))

        # Work region: the contact box grown by the reach of the flow.
        ring_cells = p.ring_width_m / cell
        flow_cells = p.flow_width_m / cell
        grow = math.ceil(flow_cells) + 1
        ny, nx = self.h_m.shape
        r0 = max(i0 + rows[0] - grow, 0)
        r1 = min(i0 + rows[-1] + 1 + grow, ny)
        c0 = max(j0 + cols[0] - grow, 0)
        c1 = min(j0 + cols[-1] + 1 + grow, nx)
        hr = self.h_m[r0:r1, c0:c1].copy()
        sr = np.full(hr.shape, np.inf)
        # The hand box holds the whole hand, so outside it S is inf already.
        a0, a1 = max(r0, i0), min(r1, i1)
        b0, b1 = max(c0, j0), min(c1, j1)
        sr[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] = sw[a0 - i0 : a1 - i0, b0 - j0 : b1 - j0]
        contact = hr > sr
        pre = hr.copy()

        before = hr[contact]
        s_c = sr[contact]
        after = s_c + p.spring_back * (before - s_c)
        hr[contact] = after
        displaced = float((before - after).sum())  # height x cells

        # The displaced dough fills rings around the patch, nearest first (module docstring, 3).
        dist, nearest = ndimage.distance_transform_edt(~contact, return_indices=True)
        top = np.minimum(pre[nearest[0], nearest[1]] - p.source_slope * cell * dist, sr)
        # Under the tilted hand the gap opens towards the palm, so the squeezed dough flows
        # mostly along the hand (u) rather than across it: weight cells by their direction.
        du = np.arange(hr.shape[1])[None, :] - nearest[1]
        dv = np.arange(hr.shape[0])[:, None] - nearest[0]
        along = (math.cos(yaw) * du + math.sin(yaw) * dv) ** 2 / np.maximum(du * du + dv * dv, 1)
        bias = (1.0 - p.axial_flow) + p.axial_flow * along
        np.minimum(top, pre + p.bulge_m * bias, out=top)
        left = displaced
        for k in range(math.ceil(flow_cells / ring_cells - 1e-9)):
            lo, hi = k * ring_cells, min((k + 1) * ring_cells, flow_cells)
            ring = (dist > lo) & (dist <= hi)
            weight = (hi + 1.0 - dist[ring]) * bias[ring]
            add = _fill(left, weight, np.maximum(top[ring] - hr[ring], 0.0))
            hr[ring] += add
            left -= float(add.sum())
            if left <= 0.0:
                break
        if left > 0.0:
            # No room left within reach: the rest raises the whole worked zone, nearest most.
            ring = (dist > 0.0) & (dist <= flow_cells)
            weight = (flow_cells + 1.0 - dist[ring]) * bias[ring]
            hr[ring] += left * weight / float(weight.sum())

        # The yield stress is exceeded only where the hand just worked the dough.
        relax(
            hr,
            p.max_slope * cell,
            p.relax_rate,
            p.relax_iterations,
            mobile=dist <= flow_cells,
            reference=True,
        )

        # Never let dough reach the grid's outermost cells: it would pile against a wall.
        if (
            (r0 == 0 and hr[0].any())
            or (r1 == ny and hr[-1].any())
            or (c0 == 0 and hr[:, 0].any())
            or (c1 == nx and hr[:, -1].any())
        ):
            raise InputError(
                f"Dough.press at ({x:.3f}, {y:.3f}) m would push dough off the simulation grid "
                f"{p.grid_extent_m}; enlarge [dough] grid_extent_m"
            )
        self.h_m[r0:r1, c0:c1] = hr
        return PressEffect(
            xy_m=(x, y),
            yaw_rad=yaw,
            initial_height_m=h0,
            contact_area_m2=float(contact.sum()) * cell * cell,
            displaced_volume_m3=displaced * cell * cell,
            window=(int(r0), int(r1), int(c0), int(c1)),
        )


@dataclass(frozen=True, eq=False)
class Trial:
    """One candidate press made on a copy of a dough (``press_batch``).

    Attributes:
        dough: the pressed copy.
        effect: what the press did.
        cells_above: cells of the copy taller than the batch's ``level_m`` (a planner over
            several models scores a weighted figure of its members' counts: not whole).
        excess_above_m: ``np.clip(h - level_m, 0, None).sum()`` of the copy (height x cells).
        height_m: the copy's highest cell.
    """

    dough: Dough
    effect: PressEffect
    cells_above: float
    excess_above_m: float
    height_m: float


def press_batch(
    dough: Dough,
    presses: Sequence[tuple[tuple[float, float], float]],
    level_m: float = 0.0,
    reference: bool = False,
    threads: int = 1,
) -> list[Trial | None]:
    """Each press on its own copy of ``dough``, and the scores planners rank them by.

    The same as ``c = dough.copy(); c.press(xy, yaw)`` for each press in turn, bit for bit
    (``tests/dough/test_heightfield_kernels.py``). A plain ``Dough`` is pressed by one
    compiled call (``heightfield_kernels.press_batch``, a ``prange`` over the presses); a
    subclass with a press of its own (``WorldDough``, ``LearnedDough``) is copied and pressed
    one press at a time.

    Args:
        dough: the dough every press starts from (left unchanged).
        presses: (xy, yaw) of each press.
        level_m: the height ``Trial.cells_above`` and ``excess_above_m`` count from.
        reference: press with the NumPy reference, one at a time (also inside
            ``pinsa.dough.grid.reference_kernels()``).
        threads: threads the compiled call may run presses on. One by default: more pay off
            only on idle cores (on a 2-core machine shared with other work, 32 presses took
            24 ms on 2 threads and 11 ms on 1), and a bench already runs one episode per core.

    Returns:
        A ``Trial`` per press, None where ``Dough.press`` would raise ``InputError`` (a
        non-finite press, or one the grid cannot hold). The trials' fields of a plain dough
        are slices of one array.

    Example:
        >>> d = Dough.random(DoughParams(), np.random.default_rng(0))
        >>> xy = d.highest_xy_m()
        >>> trials = press_batch(d, [(xy, 0.0), (xy, 1.5)], level_m=0.025)
        >>> c = d.copy()
        >>> _ = c.press(xy, 1.5)
        >>> bool(np.array_equal(trials[1].dough.h_m, c.h_m)) and trials[1].height_m == c.height_m()
        True
    """
    reference = reference or reference_kernels_on()
    if reference or type(dough) is not Dough or not presses:
        return [_trial_one_by_one(dough, xy, yaw, level_m, reference) for xy, yaw in presses]
    rows = []
    finite = []
    for xy, yaw in presses:
        x, y = (float(v) for v in np.asarray(xy, dtype=float).reshape(2))
        yaw = float(yaw)
        finite.append(all(math.isfinite(v) for v in (x, y, yaw)))
        # a non-finite press raises in Dough.press; here it is pressed nowhere, then dropped
        rows.append((x, y, math.cos(yaw), math.sin(yaw), 0.0) if finite[-1] else _NOWHERE)
    kernels = _kernels()
    before = kernels.numba.get_num_threads()
    kernels.numba.set_num_threads(max(1, min(threads, kernels.numba.config.NUMBA_NUM_THREADS)))
    try:
        fields, results, above, excess, top = kernels.press_batch(
            dough.h_m,
            dough.x_m,
            dough.y_m,
            dough._hand.s_m,
            _hand_vector(dough._hand),
            np.array(rows),
            _material_vector(dough.params),
            dough.params.relax_iterations,
            float(level_m),
        )
    finally:
        kernels.numba.set_num_threads(before)
    trials: list[Trial | None] = []
    for k, (x, y, *_) in enumerate(rows):
        status, h0, n_contact, displaced, r0, r1, c0, c1 = results[k]
        if int(status) == kernels.OFF_GRID or not finite[k]:
            trials.append(None)
            continue
        window = (int(r0), int(r1), int(c0), int(c1))
        effect = dough._effect(
            x, y, float(presses[k][1]), int(status), h0, n_contact, displaced, window
        )
        trials.append(
            Trial(dough._adopt(fields[k]), effect, int(above[k]), float(excess[k]), float(top[k]))
        )
    return trials


def _trial_one_by_one(
    dough: Dough, xy: tuple[float, float], yaw: float, level_m: float, reference: bool
) -> Trial | None:
    """``press_batch``'s one press on a copy, scored in NumPy as the planners scored it."""
    trial = dough.copy()
    try:
        effect = trial.press(xy, yaw, reference=reference)
    except InputError:
        return None
    h = trial.h_m
    return Trial(
        trial,
        effect,
        int(np.count_nonzero(h > level_m)),
        float(np.clip(h - level_m, 0.0, None).sum()),
        float(h.max()),
    )


def _fill(total: float, weight: Array, room: Array) -> Array:
    """Share up to ``total`` over cells in proportion to ``weight``, no cell above its ``room``.

    Water filling, solved exactly: cell ``i`` gets ``min(lam * weight[i], room[i])`` with the
    level ``lam`` that places ``total``, or its whole room when the rooms hold less than ``total``
    (the caller carries the rest further out). ``room`` may be ``inf``.
    """
    ok = (weight > 0.0) & (room > 0.0)
    add = np.zeros_like(weight)
    if not ok.any() or total <= 0.0:
        return add
    w, r = weight[ok], room[ok]
    ratio = r / w  # the level at which each cell is full
    order = np.argsort(ratio, kind="stable")
    rs, ws, rr = ratio[order], w[order], r[order]
    # placed(level = rs[k]) = sum of rooms of the cells full by then + level * weights of the rest
    full_before = np.concatenate(([0.0], np.cumsum(rr[:-1])))
    w_rest = np.cumsum(ws[::-1])[::-1]
    with np.errstate(invalid="ignore"):  # inf * 0 on cells with unlimited room
        placed = full_before + rs * w_rest
    k = int(np.searchsorted(placed, total, side="left"))
    if k >= rs.size:
        add[ok] = r
        return add
    lam = (total - full_before[k]) / w_rest[k]
    add[ok] = np.minimum(lam * w, r)
    return add


def principal_axis(
    dough: Dough, min_height_m: float = 0.0005
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Centroid and principal axis (PCA) of the dough's footprint: the spine of its cells.

    ``pinsa.geometry.principal_axis`` of the cells taller than ``min_height_m``, the same spine
    the camera's cloud is measured with.

    Sign convention: the returned axis has x > 0 (y > 0 when it is along y); callers that need a
    direction relative to a point flip it (see ``press_yaw_rad``).

    Args:
        dough: the dough.
        min_height_m: a cell is dough when taller than this.

    Returns:
        (centroid xy, unit axis xy), board frame.

    Raises:
        InputError: no cell is taller than ``min_height_m``.
    """
    i, j = np.nonzero(dough.h_m > min_height_m)
    if i.size == 0:
        raise InputError(f"principal_axis: no dough above {min_height_m} m")
    return geometry.principal_axis(np.column_stack([dough.x_m[j], dough.y_m[i]]))


def press_yaw_rad(dough: Dough, xy_m: tuple[float, float], min_height_m: float = 0.0005) -> float:
    """Yaw along the dough's principal axis, fingers pointing from the centroid towards ``xy_m``.

    The hand lies behind its TCP, so this puts the palm over the middle of the dough and the
    fingers towards the nearer end, as a baker presses along the spine.
    """
    (cx, cy), (ax, ay) = principal_axis(dough, min_height_m)
    if ax * (xy_m[0] - cx) + ay * (xy_m[1] - cy) < 0:
        ax, ay = -ax, -ay
    return math.atan2(ay, ax)
