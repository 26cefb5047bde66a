"""Beyond the paper: plan several presses per scan on a model of the dough (a "twin").

The paper's NN-Greedy predicts only the next highest point, because its multi-step predictors
were unreliable; so it presses twice per scan. Here the planner keeps a full height-map model:
it builds a ``Dough`` from the scan's height map and simulates each planned press on it, so the
next press is chosen on the *predicted* dough, as many times as the model is trusted
(``max_per_scan``), then the camera checks. The scan is what costs time (Home + capture +
processing, ~4.4 s of the paper's ~7.9 s per Greedy press), so fewer scans for the same presses
nearly halves T.

Two ways to choose each press on the twin:

- ``twin-greedy``: the twin's highest point (the paper's Greedy rule, K times per scan).
- ``twin-search``: among the twin's highest candidate points, the one whose simulated press
  leaves the least dough volume above H_th (ties: the lower resulting peak). It looks one press
  ahead, where Greedy only looks at where the dough is tallest.

Assumption, stated: the twin is the station's dough model (``StrategyContext.dough_model``: a
fitted ``dough_model.toml`` or a learned model, ``[model] dough_model``), else the physics of
``pinsa.dough`` with the station's ``[dough]`` and ``[hand]``. In the default simulated world
that is the physics the simulator runs, seen only through the camera's noisy, partly occluded
height map; in the other worlds (``pinsa worlds``) and on hardware it is not, and the values
must be identified from the station's presses (``pinsa collect``, then ``pinsa fit``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pinsa.dough import Dough
from pinsa.dough.heightfield import press_batch
from pinsa.dough.model import DoughModel, PhysicalModel

if TYPE_CHECKING:
    from pinsa.learning.fit import ScanPair
from pinsa.errors import InputError
from pinsa.strategies.base import Strategy, StrategyContext
from pinsa.types import DoughState, PressPoint


class TwinGreedy(Strategy):
    """Up to ``max_per_scan`` presses per scan, each at the twin's highest point."""

    name = "twin-greedy"
    max_per_scan = 5
    #: stop planning once the twin is this far below H_th: the camera confirms, it is cheap then
    margin_m = 0.0

    def __init__(self, context: StrategyContext) -> None:
        super().__init__(context)
        self.model: DoughModel = context.planner_model()

    def twin(self, state: DoughState) -> Dough:
        """A dough model built from the scan's height map on the model's own grid."""
        return self.model.from_cloud(state.cloud.points_m)

    def first(self, state: DoughState, twin: Dough) -> tuple[float, float] | None:
        """The scan's first press: the measured highest point, as Greedy would."""
        return state.highest_xy_m

    def choose(self, twin: Dough, yaw_rad: float) -> tuple[float, float] | None:
        """The next press on the twin (None: nothing worth pressing)."""
        return twin.highest_xy_m()

    def plan(self, state: DoughState, rng: np.random.Generator) -> list[PressPoint]:
        """The highest point measured, then presses chosen on the twin after each simulated one."""
        twin = self.twin(state)
        yaw = state.yaw_rad
        th = self.context.height_threshold_m - self.margin_m
        first = self.first(state, twin) or state.highest_xy_m
        source = "highest" if first == state.highest_xy_m else "twin"
        plan = [PressPoint((float(first[0]), float(first[1])), yaw, source)]
        for k in range(self.max_per_scan):
            try:
                twin.press(plan[-1].xy_m, yaw)
            except InputError:
                break  # the model's grid cannot hold this press: let the camera look
            if k == self.max_per_scan - 1 or twin.height_m() <= th:
                break
            xy = self.choose(twin, yaw)
            if xy is None:
                break
            plan.append(PressPoint((float(xy[0]), float(xy[1])), yaw, "twin"))
        return plan


class TwinSearch(TwinGreedy):
    """Each press minimises the twin's dough volume above H_th after it (one-press lookahead)."""

    name = "twin-search"
    candidates = 12
    #: candidates closer than this to a better one are skipped (they would press the same dough)
    spacing_m = 0.01

    def first(self, state: DoughState, twin: Dough) -> tuple[float, float] | None:
        """The scan's first press is chosen on the twin too."""
        return self.choose(twin, state.yaw_rad)

    def choose(self, twin: Dough, yaw_rad: float) -> tuple[float, float] | None:
        """The candidate press that leaves the least volume above the threshold."""
        th = self.context.height_threshold_m
        best: tuple[float, float, tuple[float, float]] | None = None
        points = self.candidate_points(twin)
        trials = press_batch(twin, [(xy, yaw_rad) for xy in points], level_m=th)
        for xy, trial in zip(points, trials, strict=True):
            if trial is None:
                continue  # the model's grid cannot hold this press
            score = (trial.excess_above_m, trial.height_m, xy)
            if best is None or score[:2] < best[:2]:
                best = score
        return None if best is None else best[2]

    def candidate_points(self, twin: Dough) -> list[tuple[float, float]]:
        """The twin's highest cells above H_th, at least ``spacing_m`` apart, tallest first."""
        h = twin.h_m
        xs, ys = twin.x_m, twin.y_m
        order = np.argsort(h, axis=None, kind="stable")[::-1]
        picked: list[tuple[float, float]] = []
        th = self.context.height_threshold_m
        for flat in order[:4000]:
            i, j = np.unravel_index(flat, h.shape)
            if h[i, j] <= th:
                break
            xy = (float(xs[j]), float(ys[i]))
            if all(np.hypot(xy[0] - a, xy[1] - b) >= self.spacing_m for a, b in picked):
                picked.append(xy)
                if len(picked) == self.candidates:
                    break
        return picked


class TwinSearchOnline(TwinSearch):
    """twin-search whose model is re-identified on this dough after every scan (online).

    Each scan after a plan is a labelled pair: the map the plan was made on, the presses, and
    the map now seen. Before planning, the physical model's spring-back, yield slope and flow
    along the hand are refitted on the episode's last ``window`` pairs by a few Powell steps
    (``pinsa.learning.fit.refit_online``), starting from the values in use, so the twin adapts
    to the dough in front of it. Assumption, stated: the presses were made as planned (a press
    that failed ends the episode by default, ``[task] max_press_failures = 1``).
    """

    name = "twin-search-online"
    #: the most recent pairs the refit reads (older scans of a worked dough say less)
    window = 4
    max_evaluations = 24

    def __init__(self, context: StrategyContext) -> None:
        super().__init__(context)
        if not isinstance(self.model, PhysicalModel):
            raise InputError(
                f"{self.name} refits a physical dough model; the station's is "
                f"{type(self.model).__name__} (use twin-search with a learned model)"
            )
        self.physical: PhysicalModel = self.model
        self._last: tuple[np.ndarray, list[PressPoint]] | None = None
        self._pairs: list[ScanPair] = []

    def safe_plan(self, state: DoughState, rng: np.random.Generator) -> list[PressPoint]:
        """Refit on the last scan's pair, plan, and keep the plan (as sent) for the next pair."""
        from pinsa.learning.fit import ScanPair, refit_online  # scipy, only when chosen

        seen = self.physical.from_cloud(state.cloud.points_m).h_m
        if self._last is not None:
            before, presses = self._last
            self._pairs.append(ScanPair(before, tuple((p.xy_m, p.yaw_rad) for p in presses), seen))
            recent = self._pairs[-self.window :]
            self.physical = refit_online(self.physical, recent, self.max_evaluations)
            self.model = self.physical
        plan = super().safe_plan(state, rng)
        self._last = (seen, plan)
        return plan
