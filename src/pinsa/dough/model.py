"""The model interface the planners press: a ``DoughModel`` builds a ``Dough``-like twin.

A twin planner never needs to know what kind of model it presses: it asks its model for a twin
of the scan (``from_cloud``) or of a height map (``from_map``), then copies it and presses it.
Every twin is a ``Dough`` (or a subclass that overrides ``press`` and ``copy``), so the planner
reads ``h_m``, ``x_m``, ``y_m``, ``height_m()`` and ``highest_xy_m()`` the same way on each.

- ``PhysicalModel``: the height-field physics of ``pinsa.dough.heightfield`` with a set of
  ``[dough]`` and ``[hand]`` values: the shipped ones, or those ``pinsa fit`` identified from
  the station's own presses (a ``dough_model.toml``, ``load_physical_model``).
- ``pinsa.learning.dynamics.LearnedModel``: a network's correction over a physical model.

Model files are read and written by ``pinsa.learning.model_file``.
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass

from numpy.typing import ArrayLike

from pinsa.dough.hand import HandParams
from pinsa.dough.heightfield import Dough
from pinsa.dough.params import DoughParams
from pinsa.errors import InputError


class DoughModel(abc.ABC):
    """What the twin planners simulate presses with."""

    #: a short name for reports (``default``, ``fitted``, ``learned``)
    label: str = ""

    @property
    @abc.abstractmethod
    def params(self) -> DoughParams:
        """The grid (and material) of the twins."""

    @abc.abstractmethod
    def from_map(self, h_m: ArrayLike) -> Dough:
        """A twin with the heights ``h_m`` on this model's grid."""

    def from_cloud(self, points_m: ArrayLike) -> Dough:
        """A twin of a segmented cloud (board frame), binned as ``Dough.from_cloud`` bins it."""
        return self.from_map(Dough.from_cloud(points_m, self.params).h_m)


@dataclass(frozen=True)
class PhysicalModel(DoughModel):
    """The height-field physics with one set of dough and hand values.

    Attributes:
        dough: the ``[dough]`` values.
        hand: the ``[hand]`` values.
        label: a name for reports.
    """

    dough: DoughParams = dataclasses.field(default_factory=DoughParams)
    hand: HandParams = dataclasses.field(default_factory=HandParams)
    label: str = "default"

    @property
    def params(self) -> DoughParams:
        """The dough values (grid and material)."""
        return self.dough

    def from_map(self, h_m: ArrayLike) -> Dough:
        """A plain ``Dough`` with these values."""
        return Dough(h_m, self.dough, self.hand)


def check_same_grid(model: DoughModel, params: DoughParams, where: str) -> None:
    """Refuse a model whose grid differs from ``params``' (its twins would not line up).

    Raises:
        InputError: naming both grids.
    """
    a, b = model.params, params
    if a.cell_m != b.cell_m or a.grid_extent_m != b.grid_extent_m:
        raise InputError(
            f"{where}: the dough model's grid ({a.cell_m} m cells over {a.grid_extent_m}) is "
            f"not the station's ({b.cell_m} m over {b.grid_extent_m}); refit on this station"
        )


__all__ = ["DoughModel", "PhysicalModel", "check_same_grid"]
