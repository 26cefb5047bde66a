"""Plasto-elastic dough height field pressed by a hand-shaped end-effector (DESIGN.md 4).

The dough is a height field ``h[i, j] >= 0`` on the board: row ``i`` is the y index, column ``j``
the x index, cell centres at ``x_m[j] = xmin + (j + 0.5) * cell_m`` and ``y_m[i]`` likewise (board
frame, metres; board surface z = 0). One press (``Dough.press``):

1. The hand's lower surface ``S(u, v)`` (``pinsa.sim.hand``; u along the fingers = the press yaw,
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

Assumptions, stated: the dough is a single-valued height field (no overhangs, no sticking to the
hand); the hand is rigid and comes straight down; the flow rules of steps 3-4 are a cheap stand-in
for squeeze flow of a yield-stress material, not a continuum solve. The bias along the hand
(``axial_flow``) is a modelling choice that keeps the dough oblong as the paper observes; with
``axial_flow = 0`` Greedy rounds it off (footprint aspect ~1.05 instead of ~1.3).

Calibration (``python benchmarks/bench_dough.py``; 30 seeds): ground-truth Greedy (pressing the
highest cell, yaw along the principal axis) needs 27 +- 4 presses, 20 to 39 (paper: 30), to bring
the height to 2.5 cm; the final dough covers ~340 cm^2 with a footprint aspect ~1.3. Over 800
presses on random doughs, the affected area and the mean drop correlate with the initial height at
the press point with r ~0.45 and ~0.77 (paper Fig. 3: 0.73 and 0.58).

MuJoCo: ``h_m`` already has the layout of an ``hfield``'s data (row-major, row 0 at -y, column 0 at
-x); see ``Dough.mujoco_hfield`` and ``Dough.mujoco_hfield_geometry``.

Example:
    >>> import numpy as np
    >>> dough = Dough.random(DoughParams(), np.random.default_rng(0))
    >>> v0 = dough.volume_m3()
    >>> effect = dough.press(dough.highest_xy_m(), press_yaw_rad(dough, dough.highest_xy_m()))
    >>> effect.contact_area_m2 > 0 and abs(dough.volume_m3() - v0) < 1e-12
    True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from pinsa.errors import InputError
from pinsa.sim.hand import FINGER_NAMES, HandGeometry, HandProfile, hand_profile

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DoughParams:
    """The ``[dough]`` section of the station file: grid, initial dough, material and hand.

    Attributes:
        cell_m: grid cell size.
        grid_extent_m: (xmin, xmax, ymin, ymax) of the grid, board frame; a whole number of cells.
        semi_major_m: range of the initial dome's long semi-axis.
        semi_minor_m: range of its short semi-axis.
        peak_m: range of its peak height.
        dome_exponent: profile ``(1 - r^2)^p`` of the dome (1 is a paraboloid, 0.5 an ellipsoid).
        lump_count: smooth random lumps added to the dome.
        lump_amplitude_m: lumps' heights are uniform in +-this.
        lump_sigma_m: range of the lumps' Gaussian widths.
        offset_radius_m: the dough's centre is uniform in a disc of this radius about the origin.
        spring_back: elastic recovery ``e``: a compressed cell ends at ``S + e (h - S)``.
        ring_width_m: width of each ring the displaced dough fills, nearest first.
        flow_width_m: how far from the contact patch dough moves and flows in one press.
        bulge_m: most a cell rises in one press (along the hand; less across it).
        axial_flow: in [0, 1): how much the displaced dough prefers to flow along the hand (u)
            rather than across it (0: the same in every direction).
        source_slope: a bulge stays below its nearest contact cell's height before the press by
            this much per unit of distance (so bulges do not form flat plateaus at the old peak).
        max_slope: yield slope of the dough (rise over run between neighbour cells); the fresh
            ball is settled to it, and worked dough flows until it holds.
        relax_iterations: relaxation sweeps after each press.
        relax_rate: share of a slope excess that flows per sweep, in (0, 0.5].
        initial_relax_iterations: most sweeps to settle a new dough to ``max_slope``.
        hand_tilt_deg: pitch of the hand, fingertips down and palm up.
        finger_base_u_m: u of each knuckle (thumb, index, middle, ring, little), hand lying flat,
            origin at the middle knuckle.
        finger_base_v_m: v of each knuckle (towards the thumb).
        finger_length_m: knuckle to fingertip.
        finger_angle_deg: direction of each finger from +u (spread fingers fan out).
        finger_radius_m: half thickness of each finger.
        palm_u_m: (back, front) of the palm in u.
        palm_v_m: (right, left) of the palm in v.
        palm_edge_radius_m: rounding of the palm's rim.
    """

    cell_m: float = 0.002
    grid_extent_m: tuple[float, float, float, float] = (-0.2, 0.2, -0.2, 0.2)
    semi_major_m: tuple[float, float] = (0.070, 0.095)
    semi_minor_m: tuple[float, float] = (0.045, 0.065)
    peak_m: tuple[float, float] = (0.045, 0.060)
    dome_exponent: float = 0.9
    lump_count: int = 6
    lump_amplitude_m: float = 0.004
    lump_sigma_m: tuple[float, float] = (0.010, 0.025)
    offset_radius_m: float = 0.03
    spring_back: float = 0.15
    ring_width_m: float = 0.012
    flow_width_m: float = 0.04
    bulge_m: float = 0.008
    axial_flow: float = 0.95
    source_slope: float = 0.1
    max_slope: float = 2.0
    relax_iterations: int = 8
    relax_rate: float = 0.4
    initial_relax_iterations: int = 400
    hand_tilt_deg: float = 25.0
    finger_base_u_m: tuple[float, ...] = (-0.075, -0.002, 0.0, -0.004, -0.012)
    finger_base_v_m: tuple[float, ...] = (0.030, 0.022, 0.0, -0.020, -0.038)
    finger_length_m: tuple[float, ...] = (0.060, 0.072, 0.080, 0.075, 0.060)
    finger_angle_deg: tuple[float, ...] = (55.0, 8.0, 0.0, -8.0, -18.0)
    finger_radius_m: tuple[float, ...] = (0.0105, 0.009, 0.009, 0.0085, 0.0075)
    palm_u_m: tuple[float, float] = (-0.100, 0.0)
    palm_v_m: tuple[float, float] = (-0.045, 0.035)
    palm_edge_radius_m: float = 0.008

    def grid_shape(self) -> tuple[int, int]:
        """(ny, nx) of the grid."""
        x0, x1, y0, y1 = self.grid_extent_m
        return round((y1 - y0) / self.cell_m), round((x1 - x0) / self.cell_m)

    def validate(self) -> None:
        """Check every value is physically possible.

        Raises:
            ValueError: naming the offending field and what is allowed.
        """
        if not (0.0005 <= self.cell_m <= 0.01):
            raise ValueError(f"cell_m {self.cell_m} must be between 0.0005 and 0.01 m")
        x0, x1, y0, y1 = self.grid_extent_m
        if not (x0 < x1 and y0 < y1):
            raise ValueError("grid_extent_m must be (xmin, xmax, ymin, ymax) with min < max")
        for span, name in ((x1 - x0, "x"), (y1 - y0, "y")):
            n = span / self.cell_m
            if abs(n - round(n)) > 1e-6:
                raise ValueError(
                    f"grid_extent_m's {name} span {span} m is not a whole number of cells"
                )
        for name in ("semi_major_m", "semi_minor_m", "peak_m", "lump_sigma_m"):
            lo, hi = getattr(self, name)
            if not (0.0 < lo <= hi):
                raise ValueError(f"{name} must be a range (low, high) with 0 < low <= high")
        if self.semi_minor_m[1] > self.semi_major_m[1]:
            raise ValueError("semi_minor_m may not exceed semi_major_m")
        if self.peak_m[1] > 0.2:
            raise ValueError(f"peak_m {self.peak_m} is taller than 0.2 m")
        if not (0.1 <= self.dome_exponent <= 4.0):
            raise ValueError("dome_exponent must be between 0.1 and 4")
        if self.lump_count < 0 or self.lump_amplitude_m < 0:
            raise ValueError("lump_count and lump_amplitude_m must be >= 0")
        if self.lump_amplitude_m >= self.peak_m[0]:
            raise ValueError("lump_amplitude_m must be below the lowest peak_m")
        if self.offset_radius_m < 0:
            raise ValueError("offset_radius_m must be >= 0")
        reach = self.offset_radius_m + self.semi_major_m[1] + 0.02
        if reach > min(-x0, x1, -y0, y1):
            raise ValueError(
                f"grid_extent_m {self.grid_extent_m} cannot hold a dough {reach:.3f} m from the "
                "origin (offset_radius_m + semi_major_m + 0.02 m margin); enlarge the grid"
            )
        if not (0.0 <= self.spring_back < 1.0):
            raise ValueError(f"spring_back {self.spring_back} must be in [0, 1)")
        if not (self.cell_m <= self.ring_width_m <= self.flow_width_m <= 0.1):
            raise ValueError("need cell_m <= ring_width_m <= flow_width_m <= 0.1 m")
        if not (0.0 <= self.bulge_m <= 0.1):
            raise ValueError("bulge_m must be in [0, 0.1] m")
        if not (0.0 <= self.source_slope <= 10.0):
            raise ValueError("source_slope must be in [0, 10]")
        if not (0.0 <= self.axial_flow < 1.0):
            raise ValueError(f"axial_flow {self.axial_flow} must be in [0, 1)")
        if not (0.05 <= self.max_slope <= 10.0):
            raise ValueError("max_slope must be between 0.05 and 10")
        if self.relax_iterations < 0 or self.initial_relax_iterations < 0:
            raise ValueError("relax_iterations and initial_relax_iterations must be >= 0")
        if not (0.0 < self.relax_rate <= 0.5):
            raise ValueError("relax_rate must be in (0, 0.5] (above 0.5 the flow can go negative)")
        if not (5.0 <= self.hand_tilt_deg <= 45.0):
            raise ValueError("hand_tilt_deg must be between 5 and 45 degrees")
        for name in (
            "finger_base_u_m",
            "finger_base_v_m",
            "finger_length_m",
            "finger_angle_deg",
            "finger_radius_m",
        ):
            if len(getattr(self, name)) != len(FINGER_NAMES):
                raise ValueError(
                    f"{name} needs {len(FINGER_NAMES)} values ({', '.join(FINGER_NAMES)})"
                )
        if min(self.finger_radius_m) <= 0 or any(
            ln <= 2 * r for ln, r in zip(self.finger_length_m, self.finger_radius_m, strict=True)
        ):
            raise ValueError("fingers need radius > 0 and length > 2 * radius")
        if not (self.palm_u_m[0] < self.palm_u_m[1] and self.palm_v_m[0] < self.palm_v_m[1]):
            raise ValueError("palm_u_m and palm_v_m must be (low, high) with low < high")
        pe = self.palm_edge_radius_m
        if pe <= 0 or 2 * pe >= min(
            self.palm_u_m[1] - self.palm_u_m[0], self.palm_v_m[1] - self.palm_v_m[0]
        ):
            raise ValueError("palm_edge_radius_m must be > 0 and under half the palm's size")
        hand_profile(HandGeometry.from_params(self))  # raises if the TCP is not the lowest point

    def hand(self) -> HandProfile:
        """The hand's lower-surface profile (built once per geometry, cached)."""
        return hand_profile(HandGeometry.from_params(self))


@dataclass(frozen=True)
class PressEffect:
    """What one press did.

    Attributes:
        xy_m: press point (TCP at the bottom of the press), board frame.
        yaw_rad: hand yaw (fingers along +u = (cos yaw, sin yaw)).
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

    Returns:
        The sweeps done (fewer than ``iterations`` once no excess above ``tol_m`` is left).
    """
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
        params: the parameters it was made with.
    """

    def __init__(self, h_m: ArrayLike, params: DoughParams | None = None) -> None:
        """Wrap a height field.

        Args:
            h_m: (ny, nx) heights matching ``params.grid_shape()``, finite and >= 0.
            params: grid, material and hand; the defaults when None.

        Raises:
            InputError: wrong shape, NaN or negative heights.
        """
        self.params = params if params is not None else DoughParams()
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
        self._hand = self.params.hand()

    @property
    def cell_m(self) -> float:
        """Grid cell size."""
        return self.params.cell_m

    @classmethod
    def from_cloud(cls, points_m: ArrayLike, params: DoughParams | None = None) -> Dough:
        """A dough model of a measured cloud: its height map on the model's own grid.

        The cloud's mean-height map is median-filtered (3x3) so that single-cell depth noise is
        not taken for real peaks, and the grid's border is cleared, as ``Dough`` needs room.

        Raises:
            InputError: the grid of ``params`` is not square and centred on the board origin.
        """
        from pinsa.perception.heightmap import height_map

        p = params if params is not None else DoughParams()
        x0, x1, y0, y1 = p.grid_extent_m
        ny, nx = p.grid_shape()
        if nx != ny or abs((x0 + x1) / 2) > 1e-12 or abs((y0 + y1) / 2) > 1e-12:
            raise InputError("a dough model of a cloud needs a square grid centred on the board")
        hm = height_map(points_m, (0.0, 0.0), nx, p.cell_m)
        hm = ndimage.median_filter(hm, size=3, mode="constant")
        hm[[0, -1], :] = 0.0
        hm[:, [0, -1]] = 0.0
        return cls(hm, p)

    @classmethod
    def random(cls, params: DoughParams, rng: np.random.Generator) -> Dough:
        """A fresh dough: an oblong dome with smooth lumps at a random position and yaw.

        The dome is ``peak * (1 - r^2)^p`` over an ellipse, plus Gaussian lumps that fade towards
        the rim, scaled so its top is the drawn peak, then settled to ``max_slope``.

        Args:
            params: ranges for the dome and the material.
            rng: the episode's generator (the only source of randomness).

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
        return cls(h, p)

    def copy(self) -> Dough:
        """An independent copy."""
        return Dough(self.h_m, self.params)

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

    def press(self, xy_m: tuple[float, float] | ArrayLike, yaw_rad: float) -> PressEffect:
        """Press the hand down until the TCP touches the board at ``xy_m``, then lift it.

        Args:
            xy_m: board-frame xy of the TCP (middle fingertip).
            yaw_rad: direction the fingers point, about board z.

        Returns:
            What the press did (see ``PressEffect``).

        Raises:
            InputError: a non-finite press, or one that would push dough onto the grid's edge
                (the dough is left unchanged).
        """
        x, y = (float(v) for v in np.asarray(xy_m, dtype=float).reshape(2))
        yaw = float(yaw_rad)
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise InputError(f"Dough.press: non-finite press ({x}, {y}) yaw {yaw}")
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
        relax(hr, p.max_slope * cell, p.relax_rate, p.relax_iterations, mobile=dist <= flow_cells)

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

    def mujoco_hfield(self, elevation_m: float = 0.1) -> NDArray[np.float32]:
        """The heights as MuJoCo ``hfield_data``: ``h_m / elevation_m``, float32, flattened.

        MuJoCo stores an hfield row-major with row 0 at -y and column 0 at -x, and draws vertex
        ``(row, col)`` at height ``pos_z + data * elevation_z``: exactly ``h_m``'s layout, so
        ``model.hfield_data[adr : adr + ny * nx] = dough.mujoco_hfield(size[2])`` after each press
        (then ``mujoco.mjr_uploadHField`` for the renderer). Values are clipped to [0, 1].

        Args:
            elevation_m: the hfield's ``size[2]`` (elevation_z); keep it above the tallest dough.
        """
        if elevation_m <= 0:
            raise InputError("mujoco_hfield: elevation_m must be > 0")
        return np.clip(self.h_m.ravel() / elevation_m, 0.0, 1.0).astype(np.float32)

    def mujoco_hfield_geometry(
        self, elevation_m: float = 0.1, base_m: float = 0.005
    ) -> tuple[int, int, tuple[float, float, float, float], tuple[float, float, float]]:
        """``nrow, ncol, size, pos`` of the MJCF hfield and geom that match the grid.

        MuJoCo spreads ``ncol`` vertices over ``2 * size[0]``, so ``size[0] = (nx - 1) * cell / 2``
        puts vertex ``j`` on cell centre ``x_m[j]`` when the geom sits at the grid's centre
        (board frame, z = 0 on the board surface).

        Returns:
            (nrow = ny, ncol = nx, size = (radius_x, radius_y, elevation_z, base_z),
            pos = geom position in the board frame).
        """
        ny, nx = self.h_m.shape
        c = self.cell_m
        x0, x1, y0, y1 = self.params.grid_extent_m
        size = ((nx - 1) * c / 2.0, (ny - 1) * c / 2.0, float(elevation_m), float(base_m))
        return ny, nx, size, ((x0 + x1) / 2.0, (y0 + y1) / 2.0, 0.0)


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


def press_effect_metrics(
    before_m: Array,
    after_m: Array,
    cell_m: float,
    min_drop_m: float = 0.0015,
    min_height_m: float = 0.0005,
) -> tuple[float, float]:
    """The paper's press-effect measures (sec. 4): affected area and mean height drop.

    A cell is affected when its height dropped by at least ``min_drop_m`` and it holds dough
    (``>= min_height_m``) both before and after (so a rim that merely slid is not counted).

    Args:
        before_m: heights before the press.
        after_m: heights after, same grid.
        cell_m: cell size.
        min_drop_m: the smallest visible drop (paper: 1.5 mm).
        min_height_m: dough presence threshold (paper: 0.5 mm).

    Returns:
        (A_press in m^2, |dz_avg| in m; 0 when no cell is affected).
    """
    d = after_m - before_m
    hit = (d <= -min_drop_m) & (after_m >= min_height_m) & (before_m >= min_height_m)
    n = int(hit.sum())
    if n == 0:
        return 0.0, 0.0
    return n * cell_m * cell_m, float(-d[hit].mean())


def principal_axis(
    dough: Dough, min_height_m: float = 0.0005
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Centroid and principal axis (PCA) of the dough's footprint.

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
    x = dough.x_m[j]
    y = dough.y_m[i]
    cx, cy = float(x.mean()), float(y.mean())
    dx, dy = x - cx, y - cy
    cov = np.array([[np.dot(dx, dx), np.dot(dx, dy)], [np.dot(dx, dy), np.dot(dy, dy)]])
    _, vecs = np.linalg.eigh(cov)
    ax, ay = float(vecs[0, 1]), float(vecs[1, 1])
    if ax < 0 or (ax == 0 and ay < 0):
        ax, ay = -ax, -ay
    return (cx, cy), (ax, ay)


def press_yaw_rad(dough: Dough, xy_m: tuple[float, float], min_height_m: float = 0.0005) -> float:
    """Yaw along the dough's principal axis, fingers pointing from the centroid towards ``xy_m``.

    The hand lies behind its TCP, so this puts the palm over the middle of the dough and the
    fingers towards the nearer end, as a baker presses along the spine.
    """
    (cx, cy), (ax, ay) = principal_axis(dough, min_height_m)
    if ax * (xy_m[0] - cx) + ay * (xy_m[1] - cy) < 0:
        ax, ay = -ax, -ay
    return math.atan2(ay, ax)


def greedy_flatten(
    dough: Dough, threshold_m: float = 0.025, max_presses: int = 200
) -> list[PressEffect]:
    """Ground-truth Greedy (paper Alg. 2) on the true height field, in place.

    Press the highest cell, yaw along the principal axis (``press_yaw_rad``), until the height is at
    most ``threshold_m`` or ``max_presses`` presses were made.

    Returns:
        The presses made, in order.
    """
    effects: list[PressEffect] = []
    while dough.height_m() > threshold_m and len(effects) < max_presses:
        xy = dough.highest_xy_m()
        effects.append(dough.press(xy, press_yaw_rad(dough, xy)))
    return effects


def greedy_presses_to_flat(dough: Dough, threshold_m: float = 0.025, max_presses: int = 200) -> int:
    """Presses ground-truth Greedy needs to bring a copy of ``dough`` to ``threshold_m``.

    Returns:
        The number of presses, or -1 when it was not flat after ``max_presses``.
    """
    d = dough.copy()
    n = len(greedy_flatten(d, threshold_m, max_presses))
    return n if d.height_m() <= threshold_m else -1


def sample_press_effects(
    params: DoughParams,
    rng: np.random.Generator,
    n_doughs: int = 20,
    presses_per_dough: int = 20,
    p_highest: float = 0.5,
) -> tuple[Array, Array, Array]:
    """Press random doughs and measure each press as the paper's Fig. 3 does.

    Each dough is pressed until flat or ``presses_per_dough`` times; each press goes to the highest
    point with probability ``p_highest``, else to a uniformly drawn dough cell, yaw along the spine.

    Args:
        params: dough parameters.
        rng: the only source of randomness.
        n_doughs: doughs to make.
        presses_per_dough: most presses per dough.
        p_highest: share of presses at the highest point.

    Returns:
        (initial height at the press point, affected area, mean height drop), one entry per press.
    """
    z, area, drop = [], [], []
    for _ in range(n_doughs):
        dough = Dough.random(params, rng)
        for _ in range(presses_per_dough):
            if dough.height_m() <= 0.025:
                break
            if rng.uniform() < p_highest:
                xy = dough.highest_xy_m()
            else:
                i, j = np.nonzero(dough.h_m > 0.0005)
                k = int(rng.integers(i.size))
                xy = (float(dough.x_m[j[k]]), float(dough.y_m[i[k]]))
            before = dough.h_m.copy()
            effect = dough.press(xy, press_yaw_rad(dough, xy))
            a, d = press_effect_metrics(before, dough.h_m, params.cell_m)
            z.append(effect.initial_height_m)
            area.append(a)
            drop.append(d)
    return np.array(z), np.array(area), np.array(drop)
