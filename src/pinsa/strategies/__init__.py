"""Press-point strategies behind one registry: ``make_strategy("greedy", context)``."""

from pinsa.strategies.base import Strategy, StrategyContext, known_strategies, make_strategy

__all__ = ["Strategy", "StrategyContext", "known_strategies", "make_strategy"]
