"""Greedy (paper Alg. 2): press the highest point; and Greedy-random, its benchmark twin."""

from __future__ import annotations

import numpy as np

from pinsa.strategies.base import Strategy
from pinsa.types import DoughState, PressPoint


class Greedy(Strategy):
    """One press per scan at the highest point, the hand along the dough's spine."""

    name = "greedy"

    def plan(self, state: DoughState, rng: np.random.Generator) -> list[PressPoint]:
        """Press the highest point seen."""
        return [PressPoint(state.highest_xy_m, state.yaw_rad, "highest")]


class GreedyRandom(Strategy):
    """The highest point, then a random point of the dough surface (paper 7's benchmark).

    The random point is drawn uniformly over the dough's footprint (cells of the segmented cloud),
    not over points, so the camera's denser near side is not favoured.
    """

    name = "greedy-random"

    def plan(self, state: DoughState, rng: np.random.Generator) -> list[PressPoint]:
        """Press the highest point, then a uniformly random footprint point."""
        return [
            PressPoint(state.highest_xy_m, state.yaw_rad, "highest"),
            PressPoint(random_footprint_point(state, rng), state.yaw_rad, "random"),
        ]


def random_footprint_point(
    state: DoughState, rng: np.random.Generator, cell_m: float = 0.005
) -> tuple[float, float]:
    """A point drawn uniformly over the dough's footprint (5 mm cells holding dough points)."""
    xy = state.cloud.points_m[:, :2]
    cells = np.unique(np.floor(xy / cell_m).astype(np.int64), axis=0)
    i = int(rng.integers(len(cells)))
    jitter = rng.uniform(0.0, 1.0, size=2)
    x, y = (cells[i] + jitter) * cell_m
    return float(x), float(y)
