"""Press-point strategies behind one registry: ``make_strategy("greedy", context)``.

The names, and what each strategy takes, are listed in ``pinsa.names``; the queries on them are
re-exported here for the strategies' users.
"""

from pinsa.names import (
    known_strategies,
    simulation_only,
    strategies_taking_dough_model,
    strategies_taking_model,
)
from pinsa.strategies.base import Strategy, StrategyContext, make_strategy

__all__ = [
    "Strategy",
    "StrategyContext",
    "known_strategies",
    "make_strategy",
    "simulation_only",
    "strategies_taking_dough_model",
    "strategies_taking_model",
]
