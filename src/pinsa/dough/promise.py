"""What a planner's dough model promised for each press against what the world delivered.

A planner picks the presses its model rates best; where the model is wrong, it picks the ones
the model over-rates (the optimiser's curse). The audit measures that, in simulation only,
where the true dough is known: for every press the simulated robot makes on the true dough,
a twin of the true state just before it is built on the planner's model (``DoughModel``) and
pressed at the same TCP point and yaw. Each press's figure is the loss of area above the
target height (cells above ``level_m`` times the cell's area):

- promised: true area above before, less the model twin's after its press;
- delivered: true area above before, less the true dough's after the press.

On a world that is the model (the ``default`` world, the shipped physics) the two agree within
rounding; the episode's ratio of sums (``PromiseAudit.ratio``) says by how much a planner's model
over-rates (> 1) or under-rates (< 1) the presses it chose.

The simulated robots press the true dough through ``audited_press``; the run path
(``pinsa.run``) hands a robot its audit where the robot has one (``PressesTruth``). A hardware
robot has none: there is no truth to compare with.

Example:
    >>> import numpy as np
    >>> from pinsa.dough import DoughParams
    >>> from pinsa.dough.model import PhysicalModel
    >>> truth = Dough.random(DoughParams(), np.random.default_rng(0))
    >>> audit = PromiseAudit(PhysicalModel(), 0.025)
    >>> _ = audited_press(truth, truth.highest_xy_m(), 0.0, audit)
    >>> p = audit.presses[0]
    >>> p.promised_m2 == p.delivered_m2 > 0.0, audit.ratio
    (True, 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from pinsa.dough.heightfield import Dough, PressEffect
from pinsa.dough.model import DoughModel
from pinsa.errors import InputError


def area_above_m2(h_m: np.ndarray, cell_m: float, level_m: float) -> float:
    """The area of the cells of ``h_m`` taller than ``level_m``.

    Example:
        >>> area_above_m2(np.array([[0.03, 0.02], [0.026, 0.0]]), 0.01, 0.025)
        0.0002
    """
    return float(np.count_nonzero(h_m > level_m)) * cell_m * cell_m


@dataclass(frozen=True)
class PressPromise:
    """One press: the area above the target the model said it would flatten, and the world did.

    Attributes:
        promised_m2: the model twin's loss of area above, pressed from the true state (NaN: the
            model's grid could not hold the press).
        delivered_m2: the true dough's loss of area above in that press.
    """

    promised_m2: float
    delivered_m2: float


@dataclass
class PromiseAudit:
    """The promise and delivery of every press made on a simulated true dough.

    Attributes:
        model: the planner's dough model.
        level_m: the target height (``[task] height_threshold_m``).
        presses: one ``PressPromise`` per press on the truth, in order.
    """

    model: DoughModel
    level_m: float
    presses: list[PressPromise] = field(default_factory=list)

    def promised_m2(self) -> float:
        """The sum of the promises (the presses the model could press)."""
        return sum(p.promised_m2 for p in self.presses if math.isfinite(p.promised_m2))

    def delivered_m2(self) -> float:
        """The sum of what was delivered, over the same presses as ``promised_m2``."""
        return sum(p.delivered_m2 for p in self.presses if math.isfinite(p.promised_m2))

    @property
    def ratio(self) -> float:
        """Promised over delivered (ratio of sums); NaN when nothing was delivered."""
        delivered = self.delivered_m2()
        return self.promised_m2() / delivered if delivered > 0.0 else math.nan

    def promise(self, truth: Dough, xy_m: tuple[float, float], yaw_rad: float) -> float:
        """What the model promises for a press at ``xy_m``, ``yaw_rad`` from ``truth`` as it is."""
        cell_m = truth.cell_m
        before = area_above_m2(truth.h_m, cell_m, self.level_m)
        try:
            # a grid the simulator widened (the dough_pushed fault) is not the model's: no twin
            twin = self.model.from_map(truth.h_m)
            twin.press(xy_m, yaw_rad)
        except InputError:
            return math.nan  # the model's grid cannot hold it: no promise to compare
        return before - area_above_m2(twin.h_m, twin.cell_m, self.level_m)


def audited_press(
    truth: Dough, xy_m: tuple[float, float], yaw_rad: float, audit: PromiseAudit | None
) -> PressEffect:
    """Press the true dough, and with an audit, record what its model promised for the press.

    Raises:
        InputError: as ``Dough.press`` (nothing is recorded; the dough is unchanged).
    """
    if audit is None:
        return truth.press(xy_m, yaw_rad)
    promised = audit.promise(truth, xy_m, yaw_rad)
    before = area_above_m2(truth.h_m, truth.cell_m, audit.level_m)
    effect = truth.press(xy_m, yaw_rad)
    delivered = before - area_above_m2(truth.h_m, truth.cell_m, audit.level_m)
    audit.presses.append(PressPromise(promised, delivered))
    return effect


@runtime_checkable
class PressesTruth(Protocol):
    """A simulated robot that presses the true dough through ``audited_press``."""

    audit: PromiseAudit | None


__all__ = [
    "PressPromise",
    "PressesTruth",
    "PromiseAudit",
    "area_above_m2",
    "audited_press",
]
