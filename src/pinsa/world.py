"""The ``[world]`` section and the named world variants benchmarks run on.

In simulation the dough the robot presses (the *world*) and the dough the planners simulate
(the *model*, ``pinsa.dough``) were the same physics with the same parameters, so a planner's
model was exact by construction. A real dough is not our height field. ``WorldConfig`` makes
the simulated dough differ from the model in ways a yeast dough plausibly does, each off by
default (the default world is the model, bit for bit); ``pinsa.dough.world.WorldDough`` is
the physics (its docstring says what each option does and why it is plausible).

``WORLDS`` names the variants that benchmarks run on (``pinsa worlds`` lists them; ``--world
NAME`` on ``run``, ``bench`` and ``collect`` picks one).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from pinsa.dough.params import DoughParams
from pinsa.errors import InputError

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
    )
}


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
