"""Press-point strategies behind one registry: ``make_strategy("greedy", context)``."""

from pinsa.strategies.base import (
    Strategy,
    StrategyContext,
    known_strategies,
    make_strategy,
    simulation_only,
    strategies_taking_dough_model,
    strategies_taking_model,
)

__all__ = [
    "Strategy",
    "StrategyContext",
    "known_strategies",
    "make_strategy",
    "simulation_only",
    "strategies_taking_dough_model",
    "strategies_taking_model",
]
