"""What the planner tests share: a seeded dough, its measured state, a planner's context."""

from __future__ import annotations

import numpy as np

from pinsa.dough import Dough, DoughParams
from pinsa.perception.measure import measure
from pinsa.sim.model import field_cloud
from pinsa.strategies import StrategyContext
from pinsa.types import DoughState

TH = 0.025
WORKSPACE = (-0.17, 0.17, -0.17, 0.17)


def seeded_dough(seed: int) -> Dough:
    """The shipped physics' fresh ball for ``seed``."""
    return Dough.random(DoughParams(), np.random.default_rng(seed))


def state_of(dough: Dough) -> DoughState:
    """The dough as the model station's camera measures it (its true field, no noise)."""
    return measure(field_cloud(dough, 0.003))


def context(**kw) -> StrategyContext:
    """A planner's context: the test workspace, aiming at ``TH``."""
    return StrategyContext(workspace_m=WORKSPACE, height_threshold_m=TH, **kw)
