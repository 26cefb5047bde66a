"""A physically based 3D dough: an elasto-viscoplastic continuum simulated with MLS-MPM.

The other worlds (``pinsa.dough.world``) are the planners' own height-field model with other
numbers in it. This one is physics the planners' model does not contain: the dough is a 3D
continuum of particles, simulated with the moving-least-squares material point method
(MLS-MPM, Hu et al. 2018, the method PlasticineLab and RoboCook use), pressed by the hand's real
underside, and its top surface becomes the height field ``h_m`` on the project's 2 mm grid, so
the simulated camera, perception and every truth measure read it as they read any dough.

Engine: the solver is written here as Taichi kernels. Taichi is the language MLS-MPM's
reference implementations and PlasticineLab are written in; the same kernels run multi-threaded
on a CPU and on a GPU; its wheel is 56 MB and works with NumPy 2. Genesis's and Newton's MPM
were the alternatives: both drag in torch and a large dependency tree and compile slowly on a
CPU. Taichi is imported only when this world is chosen (``pip install 'pinsa[mpm]'``);
``ti.init`` runs once per process (``PINSA_MPM_ARCH``: ``cpu``, the default, or ``gpu``;
``PINSA_MPM_THREADS``: CPU threads, 1 by default: one thread runs serialized loops without
atomics, faster than two threads with them, ``pinsa.dough.mpm_kernels``), with Taichi's offline
cache on, so a second process loads the compiled kernels instead of compiling them again.

Model, units SI (metres, seconds, kilograms, pascals), board frame (z up, board at z = 0):

- **Material** (``MpmConfig``): Hencky (StVK on the log strain) elasticity, Young's modulus
  ``youngs_pa`` 7.5 kPa and Poisson ratio ``poisson`` 0.4, with von Mises (J2) plasticity by
  return mapping on the log of F_e's singular values, as PlasticineLab's plasticine (which
  pairs the same return mapping with fixed-corotated elasticity; Hencky is the law the mapping
  is exact for, and needs no SVD: ``pinsa.dough.mpm_kernels``). The deviatoric Hencky strain is
  projected back to ``|dev eps| <= yield_pa / (2 mu)``: the Frobenius norm of the deviatoric
  Kirchhoff stress is at most ``yield_pa`` 1150 Pa (von Mises stress ``sqrt(3/2) * yield_pa``),
  a yield strain of 20 %, so a pressed dough springs back; plastic flow keeps volume. A small
  Newtonian viscous stress ``2 eta sym(grad v)`` (``viscosity_pa_s``), and while the hand holds
  and lifts and the dough settles, a velocity damping (``settle_damping_per_s``: dynamic
  relaxation, so the compressed press ends at rest, as a slow real lift would, instead of the
  dough bouncing off the board). Density ``density_kg_m3`` 1100; gravity 9.81 m/s^2; the ball
  holds its dome (yield stress over ``rho g h`` ~ 500 Pa), sagging ~1 % elastically.
  Viscoplastic: strain beyond yield returns to it with a relaxation time ``relaxation_s``
  0.14 s (a Perzyna-like overstress), so under the quick press the dough is partly elastic and
  springs back as the hand lifts, then keeps relaxing. This is the one value calibrated to the
  paper (below); rate-independent plasticity (0) flattens in about a third of Greedy's presses.
- **Calibration** (``benchmarks/bench_mpm.py``): with ``relaxation_s = 0`` ground-truth Greedy
  needs 10 presses on seed 0 whatever the yield stress (300 to 3000 Pa), modulus (5 to 30 kPa)
  or friction (0 to 5): a press driven to the board moves a plastic dough the same way whatever
  its yield stress. ``pinsa run --world mpm --strategy greedy`` (camera, perception, the flat
  rule's margin) on seeds 0-2 needs 27, 33, 33 presses with 0.14 s (37, 43, 43 with 0.2 s; 13,
  16, 15 with 0): paper Table 1, 30.
- **Board and walls**: the board is the grid plane z = 0, a Coulomb-frictional floor
  (``floor_friction``; a floured board); the grid's sides (the ``[dough]`` grid's extent) are
  closed slip walls, far from the dough.
- **Hand**: the hand's underside at the press pose (``Dough.hand_surface_m``: the same tilted
  hand, fingertip lowest, the height-field model presses with) is a kinematic collider: a grid
  node above the underside, in the hand's column, is inside the hand and may not move into it
  (its velocity relative to the hand loses its component into the hand's surface, and the rest
  slides with friction ``hand_friction``). The hand starts just above the dough, comes straight
  down at ``press_speed_m_s`` until the fingertip is ``lift_m`` above the board, holds for
  ``hold_s``, lifts ``lift_clear_m`` at ``lift_speed_m_s`` and is gone; the dough settles for
  ``settle_s``.
- **Time**: a press is compressed in time (tenths of a second instead of the robot's seconds):
  the hand's 0.4 m/s is about a tenth of the material's fastest (P) wave speed
  (``wave_speed_m_s``, 3.8 m/s at the defaults), so the press is quasi-static and the yield law,
  which has no rate, gives the shape a slow press would. Explicit MPM is stable for
  ``dt <= cfl * dx / c``: ``MpmConfig.validate`` checks ``dt_s`` against 0.5 dx / c and against
  the viscous limit ``rho dx^2 / (6 eta)``; the defaults (dx 5 mm, c 3.8 m/s) allow 6.5e-4 s and
  use 6e-4 s. A soft modulus is what allows so long a step (c grows with sqrt(E)). A press is
  then ~300 steps (~1 s on one core of an AMD EPYC with ~21k particles).
- **The ball** is the one ``Dough.random`` draws for the seed (the same as in every other world),
  filled with particles on a regular sub-grid (``particles_per_cell`` per MPM cell per axis)
  below its height field, jittered by up to a quarter spacing from the world's generator, then
  settled under gravity for ``initial_settle_s``.
- **Height field** (``MpmDough.surface_m``): per 2 mm cell, the highest particle centre over it;
  a grey closing fills the cells no particle lands in inside the footprint, a light 3x3
  smoothing within the footprint removes the particle lattice's ripple, and the footprint is
  moved by the one offset that gives it the particles' volume (``surface_offset_m``: +1.25 mm,
  half a particle, on a fresh ball; down to about -2 mm late in an episode, where the bottom
  layer hovers 3-4 mm over the board: MPM's grid boundary holds particles off it, a known
  artefact of a separating wall on a 5 mm grid, which the offset puts back on the board).
  Particle mass is conserved exactly (particles are never made or removed); the particles'
  volume ``sum V0 det F_e`` is not exactly the ball's (elastic compression under its own
  weight, ~1 %), and so neither is the height field's: within 5 % (``tests``).

Assumptions, stated: the hand is rigid and everything above its underside is hand (no dough
squeezes up between the fingers); the dough does not stick to the hand or the board (it
separates freely, with Coulomb friction while in contact); the press is charged no physical
time (the station's clock charges the robot's); the viscoplastic relaxation continues only
while a press runs (a scan sees the dough as the last press's settle left it); single
precision (Taichi's floats differ across CPUs and thread counts: determinism holds within a
tolerance, not bit for bit).

Example (not run as a doctest: it needs taichi and a second of compile):
    >>> import numpy as np  # doctest: +SKIP
    >>> d = MpmDough.random(MpmConfig(), DoughParams(), np.random.default_rng(0))  # doctest: +SKIP
    >>> effect = d.press(d.highest_xy_m(), 0.0)  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from pinsa.dough.hand import HandParams
from pinsa.dough.heightfield import Dough, PressEffect
from pinsa.dough.mpm_kernels import PAD as _PAD
from pinsa.dough.params import DoughParams
from pinsa.errors import InputError

Array = NDArray[np.float64]

#: What to install when taichi is missing.
INSTALL_HINT = "pip install 'pinsa[mpm]' (or pip install taichi==1.7.4)"
#: Environment variables: the Taichi backend (cpu or gpu) and the CPU threads it may use.
ARCH_ENV = "PINSA_MPM_ARCH"
THREADS_ENV = "PINSA_MPM_THREADS"
#: "No hand here" in the collider's height fields (Taichi floats have no inf arithmetic needs).
_NO_HAND_M = 1.0e3


@dataclass(frozen=True)
class MpmConfig:
    """The ``[world.mpm]`` section: the 3D dough's material, grid and press (module docstring).

    Attributes:
        cell_m: the MPM grid's spacing dx.
        height_m: the grid's height above the board (the dough never rises above it).
        particles_per_cell: particles per grid cell along each axis in the fresh ball.
        density_kg_m3: the dough's density.
        youngs_pa: Young's modulus.
        poisson: Poisson's ratio.
        yield_pa: yield stress: the most the deviatoric Kirchhoff stress's norm may be.
        viscosity_pa_s: Newtonian viscosity (damps the ringing; 0: none).
        relaxation_s: viscoplastic relaxation time: strain beyond yield returns to it at
            ``1 - exp(-dt / relaxation_s)`` a step (Perzyna-like overstress); 0: at once.
        floor_friction: Coulomb friction coefficient of the board.
        hand_friction: Coulomb friction coefficient of the hand.
        dt_s: time step.
        press_speed_m_s: the hand's speed down.
        lift_speed_m_s: its speed up.
        lift_clear_m: the hand lifts this far off its bottom pose, then leaves (the dough
            springs back far less).
        hold_s: time the hand rests at the bottom.
        settle_s: time the dough settles after the hand is clear.
        settle_damping_per_s: the rate velocities are damped at while the hand holds and lifts
            and the dough settles (dynamic relaxation: module docstring); 0: none.
        initial_settle_s: time a fresh ball settles under gravity before the first scan.
    """

    cell_m: float = 0.005
    height_m: float = 0.08
    particles_per_cell: int = 2
    density_kg_m3: float = 1100.0
    youngs_pa: float = 7.5e3
    poisson: float = 0.4
    yield_pa: float = 1150.0
    viscosity_pa_s: float = 1.0
    relaxation_s: float = 0.14
    floor_friction: float = 0.5
    hand_friction: float = 0.3
    dt_s: float = 6.0e-4
    press_speed_m_s: float = 0.4
    lift_speed_m_s: float = 0.5
    lift_clear_m: float = 0.005
    hold_s: float = 0.005
    settle_s: float = 0.03
    settle_damping_per_s: float = 60.0
    initial_settle_s: float = 0.15

    @property
    def wave_speed_m_s(self) -> float:
        """The dilatational (P) wave speed ``sqrt((lambda + 2 mu) / rho)``: the fastest wave."""
        e, nu = self.youngs_pa, self.poisson
        m = e * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
        return math.sqrt(m / self.density_kg_m3)

    def stable_dt_s(self) -> float:
        """The largest stable step: CFL 0.5 on the wave speed and the explicit viscous limit."""
        dt = 0.5 * self.cell_m / self.wave_speed_m_s
        if self.viscosity_pa_s > 0.0:
            dt = min(dt, self.density_kg_m3 * self.cell_m**2 / (6.0 * self.viscosity_pa_s))
        return dt

    def validate(self) -> None:
        """Check the values are physical and the time step is stable.

        Raises:
            ValueError: naming the field and what is allowed.
        """
        if not (0.002 <= self.cell_m <= 0.02):
            raise ValueError("cell_m must be in [0.002, 0.02] m")
        if not (0.02 <= self.height_m <= 0.3):
            raise ValueError("height_m must be in [0.02, 0.3] m")
        if not (1 <= self.particles_per_cell <= 4):
            raise ValueError("particles_per_cell must be in [1, 4]")
        if not (100.0 <= self.density_kg_m3 <= 5000.0):
            raise ValueError("density_kg_m3 must be in [100, 5000]")
        if not (10.0 <= self.youngs_pa <= 1.0e7):
            raise ValueError("youngs_pa must be in [10, 1e7] Pa")
        if not (0.0 <= self.poisson < 0.49):
            raise ValueError("poisson must be in [0, 0.49)")
        if not (0.0 < self.yield_pa <= 1.0e6):
            raise ValueError("yield_pa must be in (0, 1e6] Pa")
        if not (0.0 <= self.relaxation_s <= 10.0):
            raise ValueError("relaxation_s must be in [0, 10] s")
        if not (0.0 <= self.viscosity_pa_s <= 1.0e4):
            raise ValueError("viscosity_pa_s must be in [0, 1e4] Pa s")
        for name in ("floor_friction", "hand_friction"):
            if not (0.0 <= getattr(self, name) <= 5.0):
                raise ValueError(f"{name} must be in [0, 5]")
        for name in ("press_speed_m_s", "lift_speed_m_s"):
            if not (0.01 <= getattr(self, name) <= 5.0):
                raise ValueError(f"{name} must be in [0.01, 5] m/s")
        if not (0.0 <= self.settle_damping_per_s <= 1000.0):
            raise ValueError("settle_damping_per_s must be in [0, 1000] 1/s")
        if not (0.0 < self.lift_clear_m <= 0.05):
            raise ValueError("lift_clear_m must be in (0, 0.05] m")
        for name in ("hold_s", "settle_s", "initial_settle_s"):
            if not (0.0 <= getattr(self, name) <= 5.0):
                raise ValueError(f"{name} must be in [0, 5] s")
        if not (0.0 < self.dt_s <= self.stable_dt_s()):
            raise ValueError(
                f"dt_s {self.dt_s} is not stable: explicit MPM needs dt <= "
                f"{self.stable_dt_s():.2e} s here (0.5 cell_m / wave speed "
                f"{self.wave_speed_m_s:.2f} m/s, and rho dx^2 / (6 viscosity))"
            )
        if self.press_speed_m_s > 0.2 * self.wave_speed_m_s:
            raise ValueError(
                f"press_speed_m_s {self.press_speed_m_s} is not quasi-static: keep it under a "
                f"fifth of the wave speed {self.wave_speed_m_s:.2f} m/s"
            )


# ----------------------------------------------------------------------------------------------
# Taichi: imported and initialised once per process, on first use.

_TI: Any = None
#: The backend and CPU threads Taichi was started with.
_ARCH = "cpu"
_THREADS: int | None = None


def taichi() -> Any:
    """The ``taichi`` module, initialised once per process (module docstring).

    Raises:
        InputError: taichi is not installed (the message says what to install), or
            ``PINSA_MPM_ARCH`` / ``PINSA_MPM_THREADS`` is malformed.
    """
    global _TI, _THREADS, _ARCH
    if _TI is not None:
        return _TI
    # Taichi prints a banner on import and a line at init to stdout, which is the CLI's
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")
    try:
        import taichi as ti
    except ImportError:
        raise InputError(f"the mpm world needs taichi: {INSTALL_HINT}") from None
    arch_name = os.environ.get(ARCH_ENV, "cpu").strip().lower() or "cpu"
    if arch_name not in ("cpu", "gpu"):
        raise InputError(f"{ARCH_ENV}={arch_name!r}: must be cpu or gpu")
    # One thread unless asked: serialized loops scatter without atomics, which one thread does
    # 18 times faster than with them; several threads need atomics and win only on many idle
    # cores (2 threads on this 2-core machine: 6.4 s a press against 2.2 s on one).
    threads_text = os.environ.get(THREADS_ENV, "").strip() or "1"
    try:
        threads = int(threads_text)
    except ValueError:
        threads = 0
    if threads < 1:
        raise InputError(f"{THREADS_ENV}={threads_text!r}: must be a whole number >= 1")
    _ARCH, _THREADS = arch_name, threads
    kwargs: dict[str, Any] = {"cpu_max_num_threads": threads}
    with contextlib.redirect_stdout(io.StringIO()):
        ti.init(
            arch=ti.cpu if arch_name == "cpu" else ti.gpu,
            default_fp=ti.f32,
            offline_cache=True,
            log_level=ti.WARN,
            **kwargs,
        )
    _TI = ti
    return ti


# ----------------------------------------------------------------------------------------------
# The solver: one per (grid, particle budget) in a process, shared by every dough on that grid.


@dataclass(frozen=True)
class _Grid:
    """The MPM grid's layout: node (i, j, k) sits at ``lo_m + (i, j, k) * dx``."""

    dx_m: float
    lo_m: tuple[float, float, float]
    shape: tuple[int, int, int]
    fine_lo_m: tuple[float, float]
    fine_cell_m: float
    fine_shape: tuple[int, int]  # (ny, nx) of the dough's 2 mm grid


def _grid_of(params: DoughParams, cfg: MpmConfig) -> _Grid:
    dx = cfg.cell_m
    x0, x1, y0, y1 = params.grid_extent_m
    nx = math.ceil((x1 - x0) / dx - 1e-9)
    ny = math.ceil((y1 - y0) / dx - 1e-9)
    nz = math.ceil(cfg.height_m / dx - 1e-9)
    return _Grid(
        dx_m=dx,
        lo_m=(x0 - _PAD * dx, y0 - _PAD * dx, -_PAD * dx),
        shape=(nx + 2 * _PAD + 1, ny + 2 * _PAD + 1, nz + 2 * _PAD + 1),
        fine_lo_m=(x0, y0),
        fine_cell_m=params.cell_m,
        fine_shape=params.grid_shape(),
    )


_SOLVERS: dict[tuple[_Grid, int], Any] = {}


def _solver(grid: _Grid, n_max: int) -> Any:
    """The process's solver for ``grid`` holding up to ``n_max`` particles (built once)."""
    cap = 1 << max(12, math.ceil(math.log2(max(n_max, 1))))  # few sizes: few compiles
    key = (grid, cap)
    if key not in _SOLVERS:
        from pinsa.dough import mpm_kernels  # Taichi's kernels, compiled on first use

        ti = taichi()
        serial = _ARCH == "cpu" and _THREADS == 1
        _SOLVERS[key] = mpm_kernels.build_solver(ti, grid, cap, serial)
    return _SOLVERS[key]


# ----------------------------------------------------------------------------------------------
# The particle state and the dough.


@dataclass
class _Particles:
    """The particles' state, in NumPy between presses (float32, as Taichi holds it)."""

    x: NDArray[np.float32]  # (n, 3) positions
    v: NDArray[np.float32]  # (n, 3) velocities
    C: NDArray[np.float32]  # (n, 3, 3) APIC affine velocity
    b: NDArray[np.float32]  # (n, 3, 3) elastic left Cauchy-Green tensor F_e F_e^T

    def copy(self) -> _Particles:
        return _Particles(self.x.copy(), self.v.copy(), self.C.copy(), self.b.copy())


def fill_particles(
    dough: Dough, cfg: MpmConfig, rng: np.random.Generator
) -> tuple[NDArray[np.float32], float]:
    """Particles filling the space under ``dough``'s height field, and each one's volume.

    A regular sub-grid of spacing ``cell_m / particles_per_cell`` (aligned to the MPM grid),
    each point kept where it lies below the bilinear height, jittered by up to a quarter spacing.

    Returns:
        ((n, 3) float32 positions, the volume each particle stands for in m^3).
    """
    s = cfg.cell_m / cfg.particles_per_cell
    occupied = dough.h_m > 0.0
    rows = np.flatnonzero(occupied.any(axis=1))
    cols = np.flatnonzero(occupied.any(axis=0))
    c = dough.cell_m
    xlo, xhi = dough.x_m[cols[0]] - c, dough.x_m[cols[-1]] + c
    ylo, yhi = dough.y_m[rows[0]] - c, dough.y_m[rows[-1]] + c
    xs = (np.arange(math.floor(xlo / s), math.ceil(xhi / s)) + 0.5) * s
    ys = (np.arange(math.floor(ylo / s), math.ceil(yhi / s)) + 0.5) * s
    X, Y = np.meshgrid(xs, ys)
    top = dough.sample_height_m(X, Y)
    nz = math.ceil(float(top.max()) / s) + 1
    zs = (np.arange(nz) + 0.5) * s
    keep = zs[None, None, :] < top[:, :, None]
    iy, ix, iz = np.nonzero(keep)
    pts = np.column_stack([xs[ix], ys[iy], zs[iz]])
    pts += rng.uniform(-0.25 * s, 0.25 * s, size=pts.shape)
    pts[:, 2] = np.maximum(pts[:, 2], 0.0)
    return pts.astype(np.float32), s**3


class MpmDough(Dough):
    """A 3D MLS-MPM dough whose top surface is ``h_m`` (module docstring).

    ``h_m`` is rebuilt from the particles after every press; writing to it does not move them.

    Attributes:
        physics: ``"mpm"`` (what planners that read the truth check: ``oracle`` refuses it).
        mpm: the material, grid and press.
        particle_volume_m3: the volume each particle stood for in the fresh ball.
    """

    physics = "mpm"

    def __init__(
        self,
        h_m: ArrayLike,
        params: DoughParams,
        hand: HandParams | None,
        mpm: MpmConfig,
        particles: _Particles,
        particle_volume_m3: float,
    ) -> None:
        super().__init__(h_m, params, hand)
        self.mpm = mpm
        self._particles = particles
        self.particle_volume_m3 = particle_volume_m3
        self._grid = _grid_of(params, mpm)
        #: the last ``surface_m``'s offset of the top particles' centres (NaN before one)
        self.surface_offset_m = math.nan

    # -- construction -------------------------------------------------------------------------

    @classmethod
    def random(  # type: ignore[override]
        cls,
        mpm: MpmConfig,
        params: DoughParams,
        rng: np.random.Generator,
        hand: HandParams | None = None,
        world_rng: np.random.Generator | None = None,
    ) -> MpmDough:
        """A fresh 3D dough: ``Dough.random``'s ball for this ``rng``, filled and settled.

        Args:
            mpm: the material, grid and press.
            params: the ``[dough]`` section (the ball's ranges and the 2 mm grid).
            rng: draws the ball exactly as ``Dough.random`` does.
            hand: the ``[hand]`` section.
            world_rng: draws the particles' jitter (None: one spawned from ``rng``, which does
                not advance it), so the ball is the same as in every world.

        Raises:
            InputError: taichi is not installed (the message says what to install).
        """
        taichi()  # fail before any work when it is missing
        own = world_rng if world_rng is not None else rng.spawn(1)[0]
        shape = Dough.random(params, rng, hand)
        x, vol = fill_particles(shape, mpm, own)
        n = x.shape[0]
        eye = np.broadcast_to(np.eye(3, dtype=np.float32), (n, 3, 3)).copy()
        particles = _Particles(x, np.zeros_like(x), np.zeros((n, 3, 3), np.float32), eye)
        dough = cls(shape.h_m, params, hand, mpm, particles, vol)
        dough._run([("settle", mpm.initial_settle_s)], None)
        dough.h_m = dough.surface_m()
        return dough

    def copy(self) -> MpmDough:
        """An independent copy: the particles' state is copied, so a copy presses on its own."""
        return MpmDough(
            self.h_m,
            self.params,
            self.hand,
            self.mpm,
            self._particles.copy(),
            self.particle_volume_m3,
        )

    # -- state --------------------------------------------------------------------------------

    @property
    def n_particles(self) -> int:
        """How many particles make the dough (never changes)."""
        return int(self._particles.x.shape[0])

    @property
    def positions_m(self) -> NDArray[np.float32]:
        """(n, 3) particle positions, board frame (a read-only view)."""
        view = self._particles.x.view()
        view.setflags(write=False)
        return view

    def mass_kg(self) -> float:
        """The dough's mass: particles times each one's (constant) mass."""
        return self.n_particles * self.mpm.density_kg_m3 * self.particle_volume_m3

    def particle_volume_now_m3(self) -> float:
        """The particles' present volume: each one's volume times ``det F_e``."""
        J = np.sqrt(np.abs(np.linalg.det(self._particles.b.astype(np.float64))))
        return float(J.sum()) * self.particle_volume_m3

    def surface_m(self) -> Array:
        """The top surface on the 2 mm grid, rebuilt from the particles (module docstring).

        Per cell, the highest particle centre over it; a 3x3 closing fills the cells inside the
        footprint that no particle landed in, and a 3x3 binomial smoothing within the footprint
        takes the lattice's ripple out. The top particles' centres lie below the surface by
        about half a particle's height, which shrinks as the dough is flattened and its
        particles squashed: the footprint is raised by the one offset that gives the field the
        particles' present volume (``surface_offset_m``; half the fresh spacing, 1.25 mm, in a
        fresh ball, less once worked). So ``volume_m3`` is the particles' volume ``sum V0 det
        F_e`` to rounding, and the shape is the particles' top.
        """
        g = self._grid
        x = self._particles.x.astype(np.float64)
        ny, nx = g.fine_shape
        c = g.fine_cell_m
        q = np.floor((x[:, 0] - g.fine_lo_m[0]) / c).astype(np.intp)
        r = np.floor((x[:, 1] - g.fine_lo_m[1]) / c).astype(np.intp)
        ok = (q >= 0) & (q < nx) & (r >= 0) & (r < ny)
        flat = r[ok] * nx + q[ok]
        top = np.zeros(ny * nx)
        np.maximum.at(top, flat, x[ok, 2])
        hit = np.bincount(flat, minlength=ny * nx).reshape(ny, nx) > 0
        square = np.ones((3, 3), dtype=bool)
        occupied = hit | ndimage.binary_closing(hit, structure=square)
        h = ndimage.grey_closing(top.reshape(ny, nx), size=(3, 3), mode="constant", cval=0.0)
        kernel = np.array([[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]])
        num = ndimage.convolve(np.where(occupied, h, 0.0), kernel, mode="constant")
        den = ndimage.convolve(occupied.astype(np.float64), kernel, mode="constant")
        h = np.where(occupied, num / np.maximum(den, 1e-12), 0.0)
        cells = int(occupied.sum())
        offset = 0.0
        if cells:
            offset = (self.particle_volume_now_m3() / (c * c) - float(h.sum())) / cells
        self.surface_offset_m = offset
        return np.asarray(np.where(occupied, np.maximum(h + offset, 0.0), 0.0), dtype=np.float64)

    # -- the press ----------------------------------------------------------------------------

    def press(
        self,
        xy_m: tuple[float, float] | ArrayLike,
        yaw_rad: float,
        lift_m: float = 0.0,
        reference: bool = False,
    ) -> PressEffect:
        """Press the hand into the 3D dough until the fingertip is ``lift_m`` above the board.

        The hand comes down from just above the dough, holds, lifts and the dough settles
        (module docstring); then ``h_m`` is the particles' top surface. The ``PressEffect``:
        ``initial_height_m`` is ``h_m`` at the press point before (bilinear, as ``Dough``);
        ``contact_area_m2`` the 2 mm cells in which a particle's top reached the hand's
        underside during the press; ``displaced_volume_m3`` the height those cells lost,
        times their area; ``window`` the box of every cell whose height changed.

        Args:
            xy_m: board-frame xy of the TCP (middle fingertip).
            yaw_rad: direction the fingers point.
            lift_m: the fingertip stops this far above the board.
            reference: accepted for ``Dough.press``'s signature; there is one MPM press.

        Raises:
            InputError: a non-finite press, or one that pushes dough onto the grid's edge (the
                dough is left unchanged).
        """
        del reference
        x, y = (float(v) for v in np.asarray(xy_m, dtype=float).reshape(2))
        yaw = float(yaw_rad)
        lift_m = float(lift_m)
        if not all(math.isfinite(v) for v in (x, y, yaw, lift_m)) or lift_m < 0.0:
            raise InputError(f"MpmDough.press: non-finite press ({x}, {y}) yaw {yaw} lift {lift_m}")
        before = self.h_m.copy()
        h0 = float(self.sample_height_m(x, y))
        fine_s = self.hand_surface_m((x, y), yaw) + lift_m
        gap = before - fine_s
        reach = float(gap[np.isfinite(gap)].max(initial=-np.inf))
        none = PressEffect((x, y), yaw, h0, 0.0, 0.0, (0, 0, 0, 0))
        if reach <= 0.0:
            return none  # the hand reaches the board before it meets the dough
        cfg = self.mpm
        start_m = reach + 0.5 * cfg.cell_m
        phases = [
            ("down", start_m),
            ("hold", cfg.hold_s),
            ("up", cfg.lift_clear_m),
            ("settle", cfg.settle_s),
        ]
        saved = self._particles.copy()
        touched = self._run(phases, ((x, y), yaw, lift_m, fine_s))
        after = self.surface_m()
        if after[0].any() or after[-1].any() or after[:, 0].any() or after[:, -1].any():
            self._particles = saved
            raise InputError(
                f"MpmDough.press at ({x:.3f}, {y:.3f}) m pushed dough onto the simulation grid's "
                f"edge {self.params.grid_extent_m}; enlarge [dough] grid_extent_m"
            )
        self.h_m = after
        cell2 = self.cell_m * self.cell_m
        changed = np.nonzero(after != before)
        window = (0, 0, 0, 0)
        if changed[0].size:
            window = (
                int(changed[0].min()),
                int(changed[0].max()) + 1,
                int(changed[1].min()),
                int(changed[1].max()) + 1,
            )
        return PressEffect(
            xy_m=(x, y),
            yaw_rad=yaw,
            initial_height_m=h0,
            contact_area_m2=float(touched.sum()) * cell2,
            displaced_volume_m3=float(np.clip(before - after, 0.0, None)[touched].sum()) * cell2,
            window=window,
        )

    def _run(
        self,
        phases: list[tuple[str, float]],
        hand: tuple[tuple[float, float], float, float, Array] | None,
    ) -> NDArray[np.bool_]:
        """Run the phases on the solver; returns the 2 mm cells the hand touched.

        ``down`` moves the hand from the given height above its bottom pose to it, ``up`` back
        to the given height, ``hold`` and ``settle`` wait the given seconds (the hand is gone
        in ``settle``).
        """
        cfg = self.mpm
        g = self._grid
        n = self.n_particles
        sol = _solver(g, n)
        self._load(sol)
        if hand is not None:
            self._load_hand(sol, *hand)
        sol.touched.fill(0)
        e, nu = cfg.youngs_pa, cfg.poisson
        mu = e / (2.0 * (1.0 + nu))
        lam = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
        dt = cfg.dt_s
        vol = self.particle_volume_m3
        mass = cfg.density_kg_m3 * vol
        half = 0.5 * cfg.cell_m / cfg.particles_per_cell
        ret = 1.0 if cfg.relaxation_s == 0.0 else -math.expm1(-dt / cfg.relaxation_s)
        nx, ny, nz = g.shape
        z_hand = 0.0
        box = (0, nx, 0, ny, nz)
        steps = 0
        for kind, amount in phases:
            if kind == "down":
                z_hand = amount
                count, vz = math.ceil(amount / (cfg.press_speed_m_s * dt)), -cfg.press_speed_m_s
            elif kind == "up":
                count, vz = (
                    math.ceil((amount - z_hand) / (cfg.lift_speed_m_s * dt)),
                    (cfg.lift_speed_m_s),
                )
            else:
                count, vz = math.ceil(amount / dt - 1e-9), 0.0
            on = hand is not None and kind != "settle"
            keep = 1.0 if kind == "down" else math.exp(-cfg.settle_damping_per_s * dt)
            for _ in range(count):
                if steps % 20 == 0:
                    box = self._box(sol, n)
                if kind == "down":
                    z_hand = max(z_hand + vz * dt, 0.0)
                elif kind == "up":
                    z_hand += vz * dt
                sol.substep(
                    n,
                    *box,
                    dt,
                    mass,
                    vol,
                    mu,
                    lam,
                    cfg.yield_pa,
                    cfg.viscosity_pa_s,
                    cfg.floor_friction,
                    int(on),
                    z_hand,
                    vz if kind != "hold" else 0.0,
                    cfg.hand_friction,
                    half,
                    keep,
                    ret,
                )
                steps += 1
        self._store(sol)
        return np.asarray(sol.touched.to_numpy()[:, :] > 0)

    def _box(self, sol: Any, n: int) -> tuple[int, int, int, int, int]:
        """Node ranges the next steps touch: the particles' box grown by the steps' travel."""
        sol.bounds(n)
        b = sol.box.to_numpy()
        nx, ny, nz = self._grid.shape
        m = 4  # 20 steps move a particle well under 3 cells; the B-spline reaches 2 more
        return (
            max(int(b[0]) - m, 0),
            min(int(b[3]) + m + 1, nx),
            max(int(b[1]) - m, 0),
            min(int(b[4]) + m + 1, ny),
            min(int(b[5]) + m + 1, nz),
        )

    def _load(self, sol: Any) -> None:
        n = self.n_particles
        cap = sol.cap
        p = self._particles
        for field, arr in ((sol.x, p.x), (sol.v, p.v), (sol.C, p.C), (sol.b, p.b)):
            full = np.zeros((cap, *arr.shape[1:]), np.float32)
            full[:n] = arr
            field.from_numpy(full)

    def _store(self, sol: Any) -> None:
        n = self.n_particles
        self._particles = _Particles(
            sol.x.to_numpy()[:n].copy(),
            sol.v.to_numpy()[:n].copy(),
            sol.C.to_numpy()[:n].copy(),
            sol.b.to_numpy()[:n].copy(),
        )

    def _load_hand(
        self, sol: Any, xy_m: tuple[float, float], yaw: float, lift_m: float, fine_s: Array
    ) -> None:
        """The hand's underside at the bottom pose on the MPM columns (and its normal)."""
        g = self._grid
        nx, ny, _ = g.shape
        xs = g.lo_m[0] + np.arange(nx) * g.dx_m
        ys = g.lo_m[1] + np.arange(ny) * g.dx_m
        c, s = math.cos(yaw), math.sin(yaw)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        dxh, dyh = X - xy_m[0], Y - xy_m[1]
        S = self._hand.lookup(c * dxh + s * dyh, c * dyh - s * dxh) + lift_m
        # outward normal (out of the hand, into the dough) ~ (dS/dx, dS/dy, -1); vertical where
        # a neighbour is off the hand
        gx = np.zeros_like(S)
        gy = np.zeros_like(S)
        with np.errstate(invalid="ignore"):
            gx[1:-1, :] = (S[2:, :] - S[:-2, :]) / (2 * g.dx_m)
            gy[:, 1:-1] = (S[:, 2:] - S[:, :-2]) / (2 * g.dx_m)
        gx[~np.isfinite(gx)] = 0.0
        gy[~np.isfinite(gy)] = 0.0
        nrm = np.stack([gx, gy, -np.ones_like(S)], axis=-1)
        nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
        sol.hand_s.from_numpy(np.where(np.isfinite(S), S, _NO_HAND_M).astype(np.float32))
        sol.hand_n.from_numpy(nrm.astype(np.float32))
        sol.fine_s.from_numpy(np.where(np.isfinite(fine_s), fine_s, _NO_HAND_M).astype(np.float32))


def new_mpm_dough(
    mpm: MpmConfig,
    params: DoughParams,
    rng: np.random.Generator,
    hand: HandParams | None,
    world_rng: np.random.Generator | None = None,
) -> MpmDough:
    """``MpmDough.random``: what ``pinsa.dough.world.new_dough`` calls for ``physics = "mpm"``."""
    return MpmDough.random(mpm, params, rng, hand, world_rng)
