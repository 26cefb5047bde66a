"""The simulated world: the ``[world]`` section, the named variants, and the dough it makes.

In simulation the dough the robot presses (the *world*) and the dough the planners simulate
(the *model*, ``pinsa.dough``) were the same physics with the same parameters, so a planner's
model was exact by construction. A real dough is not our height field. ``WorldConfig`` (the
``[world]`` section) makes the simulated dough differ from the model in ways a yeast dough
plausibly does, each off by default (the default world is the model, bit for bit);
``WorldDough`` is that dough and ``new_dough`` makes a fresh one:

- **Per-dough material.** Spring-back, yield slope, flow along the hand and bulge are drawn per
  dough from ranges instead of taking the ``[dough]`` values: no two balls of dough have the
  same hydration, proof and temperature, so their elasticity and flow differ.
- **Creep.** After each press the dough keeps relaxing towards a lower yield slope
  (``creep_slope``) for ``creep_sweeps`` sweeps over the whole dough: a yeast dough is
  visco-elastic, its gluten network relaxes under its own weight for seconds after it was
  worked, so the next scan sees more spreading (and a lower rim slope) than the press made.
- **Adhesion.** As the hand lifts, a tacky dough sticks to it in a few spots and is pulled up
  with it (``adhesion_m`` high, ``adhesion_spots`` spots drawn per press within the contact
  patch), taking the volume from the rest of the patch: small peaks where the model has a flat
  imprint.
- **A hand that stops short.** A cobot presses under a force limit: on a tall, stiff dough the
  descent ends before the fingertip reaches the board, ``stop_short_gain`` times the dough's
  height at the press point (at most ``stop_short_max_m``); the model assumes it always does.

Assumptions, stated: the world is still a single-valued height field with exact volume
conservation; creep is a slope-limited relaxation (not a time-resolved visco-elastic law: it is
charged per press, not per second); adhesion's spots are Gaussian bumps with their volume
taken in proportion to the patch's heights; the hand's stop-short gap grows linearly with the
local height (a linear-spring dough under a fixed force limit).

**Physics.** ``physics = "mpm"`` swaps the height field for a physically based 3D dough
(``pinsa.dough.mpm``: an elasto-viscoplastic continuum simulated with MLS-MPM on Taichi, an
optional extra), whose material is the ``[world.mpm]`` table (``MpmConfig``); the options
above belong to the height-field world and must stay off with it.

``WORLDS`` names the variants that benchmarks run on (``pinsa worlds`` lists them; ``--world
NAME`` on ``run``, ``bench`` and ``collect`` picks one).

The section is plain data beside ``DoughParams`` and the physics is the model's, so both live in
the model package: the station file (``pinsa.config``) composes the section, the simulator and
the model backend read it, and nothing here imports above the dough model.

Example:
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> d = WorldDough.random(WORLDS["creep"].config, DoughParams(), rng)
    >>> v0 = d.volume_m3()
    >>> _ = d.press(d.highest_xy_m(), 0.0)
    >>> abs(d.volume_m3() - v0) < 1e-12
    True
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinsa.dough.hand import HandParams
from pinsa.dough.heightfield import Dough, PressEffect, relax
from pinsa.dough.mpm import MpmConfig
from pinsa.dough.params import DoughParams
from pinsa.errors import InputError

Array = NDArray[np.float64]

#: What ``[world] physics`` may be.
PHYSICS = ("heightfield", "mpm")

#: The material values a world may draw per dough: WorldConfig field -> DoughParams field.
MATERIAL_RANGES = {
    "spring_back_range": "spring_back",
    "max_slope_range": "max_slope",
    "axial_flow_range": "axial_flow",
    "bulge_range_m": "bulge_m",
}


@dataclass(frozen=True)
class WorldConfig:
    """The ``[world]`` section: how the simulated dough differs from the model (all off).

    Attributes:
        spring_back_range: (low, high) to draw each dough's spring-back from; empty: the
            ``[dough]`` value.
        max_slope_range: the same for the yield slope.
        axial_flow_range: the same for the flow along the hand.
        bulge_range_m: the same for the bulge.
        creep_slope: the yield slope the dough keeps relaxing to after each press; 0: no creep.
        creep_sweeps: relaxation sweeps of creep after each press.
        adhesion_m: height the hand pulls a sticky spot up as it lifts; 0: no adhesion.
        adhesion_spots: spots per press.
        adhesion_sigma_m: width of a spot.
        stop_short_gain: the hand stops this share of the local dough height above the board;
            0: it always reaches the board.
        stop_short_max_m: the most it stops short.
        physics: ``"heightfield"`` (the model's physics, with the options above) or ``"mpm"``
            (the 3D dough of ``pinsa.dough.mpm``).
        mpm: the 3D dough's material, grid and press (``[world.mpm]``; read when
            ``physics = "mpm"``).
    """

    spring_back_range: tuple[float, ...] = ()
    max_slope_range: tuple[float, ...] = ()
    axial_flow_range: tuple[float, ...] = ()
    bulge_range_m: tuple[float, ...] = ()
    creep_slope: float = 0.0
    creep_sweeps: int = 0
    adhesion_m: float = 0.0
    adhesion_spots: int = 3
    adhesion_sigma_m: float = 0.005
    stop_short_gain: float = 0.0
    stop_short_max_m: float = 0.006
    physics: str = "heightfield"
    mpm: MpmConfig = field(default_factory=MpmConfig)

    def validate(self) -> None:
        """Check ranges and amounts.

        Raises:
            ValueError: naming the field and what is allowed.
        """
        for name, target in MATERIAL_RANGES.items():
            r = getattr(self, name)
            if r and (len(r) != 2 or r[0] > r[1]):
                raise ValueError(f"{name} must be empty or [low, high] with low <= high")
            if r:
                try:
                    dataclasses.replace(DoughParams(), **{target: r[0]}).validate()
                    dataclasses.replace(DoughParams(), **{target: r[1]}).validate()
                except ValueError as exc:
                    raise ValueError(f"{name} {list(r)}: {exc}") from None
        if not (self.creep_slope == 0.0 or 0.05 <= self.creep_slope <= 10.0):
            raise ValueError("creep_slope must be 0 (no creep) or between 0.05 and 10")
        if not (0 <= self.creep_sweeps <= 200):
            raise ValueError("creep_sweeps must be in [0, 200]")
        if not (0.0 <= self.adhesion_m <= 0.02):
            raise ValueError("adhesion_m must be in [0, 0.02] m")
        if not (1 <= self.adhesion_spots <= 20):
            raise ValueError("adhesion_spots must be in [1, 20]")
        if not (0.001 <= self.adhesion_sigma_m <= 0.03):
            raise ValueError("adhesion_sigma_m must be in [0.001, 0.03] m")
        if not (0.0 <= self.stop_short_gain <= 0.5):
            raise ValueError("stop_short_gain must be in [0, 0.5]")
        if not (0.0 <= self.stop_short_max_m <= 0.02):
            raise ValueError("stop_short_max_m must be in [0, 0.02] m")
        if self.physics not in PHYSICS:
            raise ValueError(f"physics {self.physics!r}: must be one of {', '.join(PHYSICS)}")
        self.mpm.validate()
        if self.physics == "mpm":
            base = WorldConfig(physics="mpm", mpm=self.mpm)
            changed = [
                f.name
                for f in dataclasses.fields(self)
                if getattr(self, f.name) != getattr(base, f.name)
            ]
            if changed:
                raise ValueError(
                    f"{', '.join(changed)}: options of the height-field world; the mpm world "
                    "has its own physics ([world.mpm]); leave them out"
                )

    @property
    def is_model(self) -> bool:
        """True when the world is exactly the model (every option off)."""
        return self == WorldConfig()

    def draw_material(self, params: DoughParams, rng: np.random.Generator) -> DoughParams:
        """One dough's material: each ranged value drawn uniformly, the rest as ``params``.

        Draws nothing (and returns ``params`` itself) when no range is set.
        """
        changes: dict[str, Any] = {
            target: float(rng.uniform(*getattr(self, name)))
            for name, target in MATERIAL_RANGES.items()
            if getattr(self, name)
        }
        return dataclasses.replace(params, **changes) if changes else params


@dataclass(frozen=True)
class WorldVariant:
    """A named world that benchmarks run on.

    Attributes:
        name: what ``--world`` takes.
        summary: one line for ``pinsa worlds``.
        config: its ``[world]`` section.
    """

    name: str
    summary: str
    config: WorldConfig


_VARIED: dict[str, Any] = {
    "spring_back_range": (0.08, 0.30),
    "max_slope_range": (1.2, 2.8),
    "axial_flow_range": (0.6, 0.98),
    "bulge_range_m": (0.004, 0.014),
}

WORLDS: dict[str, WorldVariant] = {
    v.name: v
    for v in (
        WorldVariant(
            "default", "the model's own physics and parameters (the model is exact)", WorldConfig()
        ),
        WorldVariant(
            "varied",
            "each dough draws its spring-back, yield slope, flow along the hand and bulge",
            WorldConfig(**_VARIED),
        ),
        WorldVariant(
            "creep",
            "varied material, and the dough keeps spreading after every press (yield slope 1.2)",
            WorldConfig(**_VARIED, creep_slope=1.2, creep_sweeps=12),
        ),
        WorldVariant(
            "sticky-stiff",
            "varied material, stiffer (spring-back 0.2-0.35); the hand stops short and sticks",
            WorldConfig(
                **{**_VARIED, "spring_back_range": (0.2, 0.35)},
                adhesion_m=0.004,
                stop_short_gain=0.12,
            ),
        ),
        WorldVariant(
            "mpm",
            "a physically based 3D dough (MLS-MPM on Taichi; pip install 'pinsa[mpm]')",
            WorldConfig(physics="mpm"),
        ),
    )
}


#: The worlds whose physics is the height field (cheap, compiled, and with a NumPy reference);
#: the mpm world is slow and needs taichi, so checks that sweep every world sweep these.
HEIGHTFIELD_WORLDS = tuple(n for n, v in WORLDS.items() if v.config.physics == "heightfield")


def world_variant(name: str) -> WorldVariant:
    """The variant called ``name``.

    Raises:
        InputError: unknown name (the message lists the known ones).
    """
    try:
        return WORLDS[name]
    except KeyError:
        raise InputError(
            f"--world {name!r}: no such world; known: {', '.join(WORLDS)} (see 'pinsa worlds')"
        ) from None


class WorldDough(Dough):
    """The simulated dough: ``Dough``'s press, then the world's mechanisms (module docstring).

    Attributes:
        world: the world's options.
        rng: the generator adhesion's spots are drawn from (None: no adhesion).
    """

    def __init__(
        self,
        h_m: Array,
        params: DoughParams,
        hand: HandParams | None,
        world: WorldConfig,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(h_m, params, hand)
        self.world = world
        self.rng = rng

    @classmethod
    def random(  # type: ignore[override]
        cls,
        world: WorldConfig,
        params: DoughParams,
        rng: np.random.Generator,
        hand: HandParams | None = None,
        world_rng: np.random.Generator | None = None,
    ) -> WorldDough:
        """A fresh dough of this world.

        The ball is drawn from ``rng`` exactly as ``Dough.random`` draws it; the material and
        adhesion's spots come from ``world_rng`` (None: one spawned from ``rng``, which does
        not advance it), so the ball's shape is the same in every world.
        """
        own = world_rng if world_rng is not None else rng.spawn(1)[0]
        material = world.draw_material(params, own)
        shape = Dough.random(material, rng, hand)
        return cls(shape.h_m, material, hand, world, own)

    def copy(self) -> WorldDough:
        """An independent copy, its generator too: a copy presses as this dough would next.

        The planner that plans on the truth (``oracle``) presses copies; sharing the generator
        would spend this dough's adhesion draws on them.
        """
        rng = copy.deepcopy(self.rng) if self.rng is not None else None
        return WorldDough(self.h_m, self.params, self.hand, self.world, rng)

    def stop_short_m(self, xy_m: tuple[float, float], reference: bool = False) -> float:
        """How far above the board the hand stops on this dough at ``xy_m``."""
        w = self.world
        if w.stop_short_gain == 0.0:
            return 0.0
        h = self.initial_height_m(xy_m, reference)
        return min(w.stop_short_gain * h, w.stop_short_max_m)

    def press(
        self,
        xy_m: tuple[float, float] | object,
        yaw_rad: float,
        lift_m: float = 0.0,
        reference: bool = False,
    ) -> PressEffect:
        """Press as the model does, the hand stopping short where the world says; then stick.

        Then the dough sticks to the lifting hand and creeps, where the world says so.
        ``reference`` as ``Dough.press``: the press, the contact patch adhesion reads and
        creep's sweeps are compiled unless it is set; adhesion's spots (drawn from ``rng``,
        shaped with NumPy's ``exp``) are NumPy's either way, so both paths draw alike.

        Raises:
            InputError: as ``Dough.press``; the dough is left unchanged.
        """
        x, y = (float(v) for v in np.asarray(xy_m, dtype=float).reshape(2))
        gap = self.stop_short_m((x, y), reference) + lift_m
        before = self.h_m.copy()
        effect = super().press((x, y), yaw_rad, lift_m=gap, reference=reference)
        if effect.contact_area_m2 == 0.0:
            return effect
        try:
            if self.world.adhesion_m > 0.0 and self.rng is not None:
                self._adhere(before, (x, y), yaw_rad, gap, reference)
            if self.world.creep_slope > 0.0 and self.world.creep_sweeps > 0:
                self._creep(reference)
        except InputError:
            self.h_m[...] = before
            raise
        return effect

    def _adhere(
        self,
        before: Array,
        xy_m: tuple[float, float],
        yaw_rad: float,
        gap_m: float,
        reference: bool = False,
    ) -> None:
        """Pull a few spots of the contact patch up with the hand; the patch pays the volume."""
        assert self.rng is not None
        w = self.world
        patch, i, j = self.contact_patch(before, xy_m, yaw_rad, gap_m, reference)
        if i.size == 0:
            return
        k = self.rng.integers(i.size, size=w.adhesion_spots)
        sx = self.x_m[j[k]]
        sy = self.y_m[i[k]]
        amp = self.rng.uniform(0.3, 1.0, size=w.adhesion_spots) * w.adhesion_m
        r = math.ceil(3 * w.adhesion_sigma_m / self.cell_m)
        i0, i1 = max(int(i.min()) - r, 1), min(int(i.max()) + 1 + r, self.h_m.shape[0] - 1)
        j0, j1 = max(int(j.min()) - r, 1), min(int(j.max()) + 1 + r, self.h_m.shape[1] - 1)
        X, Y = np.meshgrid(self.x_m[j0:j1], self.y_m[i0:i1])
        bump = np.zeros(X.shape)
        for bx, by, a in zip(sx, sy, amp, strict=True):
            bump += a * np.exp(-((X - bx) ** 2 + (Y - by) ** 2) / (2 * w.adhesion_sigma_m**2))
        sub = self.h_m[i0:i1, j0:j1]
        bump *= sub > 0.0  # dough sticks where there is dough
        pay = patch[i0:i1, j0:j1] * sub
        total, pool = float(bump.sum()), float(pay.sum())
        if total <= 0.0 or pool <= 0.0:
            return
        scale = min(1.0, 0.5 * pool / total)  # never take more than half the patch
        bump *= scale
        sub += bump - pay * (float(bump.sum()) / pool)
        np.maximum(sub, 0.0, out=sub)

    def _creep(self, reference: bool = False) -> None:
        """Relax the whole dough towards ``creep_slope`` (closed borders: volume kept)."""
        w = self.world
        rows = np.flatnonzero(self.h_m.any(axis=1))
        cols = np.flatnonzero(self.h_m.any(axis=0))
        m = 2 + w.creep_sweeps // 4
        ny, nx = self.h_m.shape
        i0, i1 = max(rows[0] - m, 1), min(rows[-1] + 1 + m, ny - 1)
        j0, j1 = max(cols[0] - m, 1), min(cols[-1] + 1 + m, nx - 1)
        sub = self.h_m[i0:i1, j0:j1]
        relax(
            sub,
            w.creep_slope * self.cell_m,
            self.params.relax_rate,
            w.creep_sweeps,
            reference=reference,
        )
        if (i0 == 1 and sub[0].any()) or (i1 == ny - 1 and sub[-1].any()):
            raise InputError(
                "the dough crept off the simulation grid; enlarge [dough] grid_extent_m"
            )
        if (j0 == 1 and sub[:, 0].any()) or (j1 == nx - 1 and sub[:, -1].any()):
            raise InputError(
                "the dough crept off the simulation grid; enlarge [dough] grid_extent_m"
            )


def new_dough(
    world: WorldConfig,
    params: DoughParams,
    rng: np.random.Generator,
    hand: HandParams | None,
    world_rng: np.random.Generator | None = None,
) -> Dough:
    """A fresh dough of ``world``: a plain ``Dough`` when the world is the model.

    An ``MpmDough`` (``pinsa.dough.mpm``) when ``world.physics`` is ``"mpm"``: the same ball,
    its particles' jitter drawn from ``world_rng``.

    Args:
        world: the ``[world]`` section.
        params: the ``[dough]`` section (the model's values, which the world varies).
        rng: draws the ball (as ``Dough.random``).
        hand: the ``[hand]`` section.
        world_rng: draws the world's material and adhesion (None: spawned from ``rng``).

    Raises:
        InputError: the mpm world without taichi installed (the message says what to install).
    """
    if world.physics == "mpm":
        from pinsa.dough.mpm import MpmDough

        return MpmDough.random(world.mpm, params, rng, hand, world_rng)
    if world.is_model:
        return Dough.random(params, rng, hand)
    return WorldDough.random(world, params, rng, hand, world_rng)
