"""NN-Greedy (paper Alg. 3): the highest point, then the predictor's next highest, per scan."""

from __future__ import annotations

import numpy as np

from pinsa.errors import InputError
from pinsa.strategies.base import Strategy, StrategyContext
from pinsa.types import DoughState, PressPoint


class NNGreedy(Strategy):
    """Press the highest point, then where the one-step predictor says the next highest will be."""

    name = "nn-greedy"

    def __init__(self, context: StrategyContext) -> None:
        super().__init__(context)
        if context.model_path is None:
            raise InputError(
                "nn-greedy needs a predictor: pass --model MODEL.pt; make one with "
                "'pinsa collect --out data.h5 && pinsa train data.h5 --out MODEL.pt'"
            )
        from pinsa.learning.predictor import Predictor

        self.predictor = Predictor.load(context.model_path)

    def plan(self, state: DoughState, rng: np.random.Generator) -> list[PressPoint]:
        """Press the highest point and the predicted next highest point."""
        first = PressPoint(state.highest_xy_m, state.yaw_rad, "highest")
        x, y = self.predictor.predict_next_highest(state, state.highest_xy_m)
        return [first, PressPoint((float(x), float(y)), state.yaw_rad, "predicted")]
