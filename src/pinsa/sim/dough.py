"""Plasto-elastic dough height field pressed by a hand-shaped end-effector (DESIGN.md 4)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DoughParams:
    """Placeholder: the dough-physics helper replaces this module."""

    cell_m: float = 0.002
    grid_extent_m: tuple[float, float, float, float] = (-0.2, 0.2, -0.2, 0.2)
