"""Beyond the paper: ``mpc`` that plans against its model's error (``mpc-robust``).

``mpc``'s beam search picks, among many candidate presses, the ones its model rates best; where
the model is wrong it picks the ones the model over-rates (the optimiser's curse: on a 3D dough
mpc's model promised 1.54x the loss of above-target area the dough delivered, issue 25).
``mpc-robust`` is the same search (``pinsa.strategies.mpc``) with these changes:

1. **Several models.** The twin is an ensemble (``EnsembleDough``): the station's model and
   variants of its physics (``VARIANTS``: one value each moved to an end of the ``varied``
   world's ranges, and the flow along the hand down to 0.2, nearly the same in every
   direction), all pressed alike. A candidate is scored by its members' weighted mean plus
   ``kappa`` weighted standard deviations of the cells left above the target (and of the top),
   so a press whose gain rests on one model's flow being right loses to one that is good under
   all of them.
2. **Weighted by the scans.** After every scan, each member's prediction of it (the twin of
   the last scan pressed with the plan) is compared with what the camera saw (the map's mean
   absolute error over the footprint); members whose mean error over the episode is more than
   ``keep_within`` above the best member's get no weight, and the best member leads (its map is
   the one candidates are drawn from). On a dough that is the model the shipped physics
   predicts best, and only the variants that predict about as well keep a say.
3. **The error, measured online, sets the trust.** The measured height error per press (the
   predicted H against the seen one, over ``sqrt`` of the presses planned) replaces
   ``height_error_m`` where it is larger, so a plan is trusted less near the target. Each scan
   also compares what the plan promised (the loss of area above H_th from the last scan to the
   prediction) with what was delivered (to the scan now); their ratio of sums over the
   episode is ``delivery`` (with a prior of ``prior_m2`` promised and delivered alike). With
   ``adapt_commit`` it caps the presses planned before the next scan at ``max_per_scan *
   delivery / commit_below`` once it falls below ``commit_below``; off by default: on the
   height-field worlds it only ever fell that low on ``sticky-stiff``, whose hand stops short
   (the presses land where planned and do less), and there the extra scans cost more time
   than they saved presses (12 seeds: 26.8 presses, 126 s, against 25.9 and 121 s without).
4. **A model it distrusts does not choose the flow.** Once ``delivery`` is below
   ``distrust_below`` (0.4: the model promised 2.5x what the dough did) from the
   ``distrust_after``-th scan compared on, the search's
   candidates are twin-search's, which do not hinge on the model's flow direction being right
   (the hand along the spine either way, the fingertip on the point), and what a sequence
   leaves is counted as the volume above the target (``SearchSettings.volume_share``), the
   figure a model's press predicts better than the area. On the height-field worlds the
   delivery stays above it; on the ``mpm`` world (a 3D dough whose area above H_th the model
   over-promises ~3x for every planner, Greedy's presses too) it falls to 0.1-0.35 after the
   first scan. There, on seeds 0-7 (timing ``paper``, paired), mpc-robust takes 33.4 presses
   and 143 s, mpc 37.8 and 167 s, twin-search 34.4 and 140 s, Greedy 34.6 and 276 s. On seeds
   0-3: 30.0 presses and 128 s; the cautious candidates with the cells still counted, 31.5 and
   143 s; no distrust at all, 33.5 and 150 s (as mpc). No planner's presses are far from
   Greedy's there.

Also measured and left off (6 seeds each on default, varied, creep, sticky-stiff and the dough
below, against the 4-variant ensemble with the commitment cap; ``refit_lead``): refitting the
leading member online on the episode's scan pairs as twin-search-online does (no gain beyond the
seeds' spread: 13.7 against 14.2 presses on default, 21.3 against 18.3 on the dough below);
``kappa = 0`` (the members' mean, no deviation: within the spread everywhere); and counting what
is left as the volume above the target instead of the cells (twin-search's rule), with stiffer
variants, on the ``mpm`` world's seed 0 (29 presses either way).

On a dough whose flow is nearly the same in every direction and which is stiffer than the
model (``[world] axial_flow_range = [0.1, 0.1]``, ``spring_back_range = [0.25, 0.25]``), where
mpc's model promises 1.38x what the dough delivers for its presses, the ensemble presses 0.87x
as often as mpc (12 seeds); on the worlds the shipped model's variants span it
is level with mpc or better (``benchmarks/bench_robust.py``). Its search costs about 3x mpc's
(5 variants, most of them dropped after the first scans): 2-3 s an episode on this machine.

Assumptions, stated: the presses were made as planned (a press that failed ends the episode by
default, ``[task] max_press_failures = 1``); the variants exist only for the physical model (a
learned ``[model] dough_model`` is planned on alone, with the online measures of 3 and 4).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from pinsa.dough import Dough, PressEffect
from pinsa.dough.heightfield import Trial, press_batch
from pinsa.dough.model import DoughModel, PhysicalModel
from pinsa.dough.promise import area_above_m2
from pinsa.errors import InputError
from pinsa.strategies.base import StrategyContext
from pinsa.strategies.mpc import MPC, Press
from pinsa.types import DoughState, PressPoint

if TYPE_CHECKING:
    from pinsa.learning.fit import ScanPair

#: The ensemble's variants of the station's physics: one ``[dough]`` value each, moved to an end
#: of the ``varied`` world's range (``pinsa.dough.world``): the flow along the hand, the
#: spring-back, the yield slope and the bulge; the station's own model is always the first.
VARIANTS: tuple[dict[str, Any], ...] = (
    {"axial_flow": 0.6},
    {"axial_flow": 0.2},
    {"spring_back": 0.3},
    {"max_slope": 1.2},
    {"bulge_m": 0.014},
)
#: A map cell holds dough above this (``pinsa.learning.fit.FOOTPRINT_M``).
FOOTPRINT_M = 0.0005


class EnsembleDough(Dough):
    """Twins of one dough on several models, pressed alike; it reads as its leading member.

    ``h_m`` (and everything ``Dough`` derives from it: candidates, the spine) is the first
    member's; ``height_m`` is the weighted pessimistic figure of the members' tops.

    Attributes:
        members: one twin per model, the leading one first.
        weights: each member's weight (sum 1).
        kappa: standard deviations added to the weighted mean in ``aggregate``.
    """

    def __init__(self, members: list[Dough], weights: np.ndarray, kappa: float) -> None:
        lead = members[0]
        # the lead's field itself, grid and hand: no copy (a press changes a field in place)
        self.params, self.hand, self.h_m = lead.params, lead.hand, lead.h_m
        self.x_m, self.y_m, self._hand = lead.x_m, lead.y_m, lead._hand
        self.members = members
        self.weights = weights
        self.kappa = kappa

    def aggregate(self, values: np.ndarray) -> float:
        """The weighted mean of one figure per member plus ``kappa`` weighted deviations."""
        w = self.weights
        mean = float(w @ values)
        return mean + self.kappa * math.sqrt(max(float(w @ (values - mean) ** 2), 0.0))

    def height_m(self) -> float:
        """The members' tops, aggregated pessimistically."""
        return self.aggregate(np.array([m.height_m() for m in self.members]))

    def copy(self) -> EnsembleDough:
        """An independent copy of every member."""
        return EnsembleDough([m.copy() for m in self.members], self.weights, self.kappa)

    def press(
        self,
        xy_m: tuple[float, float] | ArrayLike,
        yaw_rad: float,
        lift_m: float = 0.0,
        reference: bool = False,
    ) -> PressEffect:
        """Press every member alike; the lead's effect.

        Raises:
            InputError: a member's grid cannot hold the press (every member is left as it was).
        """
        before = [m.h_m.copy() for m in self.members]
        try:
            effects = [m.press(xy_m, yaw_rad, lift_m, reference) for m in self.members]
        except InputError:
            for m, h in zip(self.members, before, strict=True):
                m.h_m[...] = h
            raise
        return effects[0]


def ensemble_batch(dough: Dough, presses: list[Press], target_m: float) -> list[Trial | None]:
    """``press_batch`` on every member; each trial scored by ``EnsembleDough.aggregate``.

    A press some member's grid cannot hold is None; the trial's effect is the lead's (the
    search skips a press that touches no dough by it).
    """
    if not isinstance(dough, EnsembleDough):
        return press_batch(dough, presses, target_m)
    per_member = [press_batch(m, presses, target_m) for m in dough.members]
    trials: list[Trial | None] = []
    for k in range(len(presses)):
        each = [batch[k] for batch in per_member]
        if any(t is None for t in each):
            trials.append(None)
            continue
        known = [t for t in each if t is not None]
        child = EnsembleDough([t.dough for t in known], dough.weights, dough.kappa)
        trials.append(
            Trial(
                child,
                known[0].effect,
                child.aggregate(np.array([t.cells_above for t in known], dtype=float)),
                child.aggregate(np.array([t.excess_above_m for t in known])),
                child.aggregate(np.array([t.height_m for t in known])),
            )
        )
    return trials


@dataclass
class _Prediction:
    """What the last plan predicted: the scan it started from, the members after its presses."""

    before_m: np.ndarray
    presses: tuple[Press, ...]
    members_m: list[np.ndarray]


class RobustMPC(MPC):
    """mpc's search over an ensemble of models, weighted by the scans, trusting by its error.

    Attributes (the module docstring says what they do):
        kappa: weighted standard deviations over the members added to a candidate's score.
        keep_within: a member keeps its weight while its mean prediction error is within this
            share of the best member's.
        prior_m2: the area promised and delivered alike that ``delivery`` starts from.
    """

    name = "mpc-robust"
    kappa = 1.0
    keep_within = 0.15
    prior_m2 = 0.0015
    #: the mechanisms, each on its own switch (the module docstring says what each measured)
    use_variants = True
    adapt_commit = False
    adapt_trust = True
    #: below this delivery the presses per scan shrink: ``max_per_scan * delivery /
    #: commit_below`` (the camera's own twin delivers ~0.9 of the promise where the world is
    #: the model: rims it reads low)
    commit_below = 0.7
    #: the variants of the station's physics (``VARIANTS``)
    variants: tuple[dict[str, Any], ...] = VARIANTS
    #: refit the leading member on the episode's last ``window`` scan pairs after each scan
    #: (``pinsa.learning.fit.refit_online``, as twin-search-online does)
    refit_lead = False
    window = 4
    max_evaluations = 24
    #: below this delivery the model's flow is not trusted: the candidates are twin-search's
    #: (the hand along the spine either way, the fingertip on the point) and what is left
    #: counts ``cautious_volume_share`` as the volume above the target; 0: never
    distrust_below = 0.4
    #: ... from this many scans compared on (the first plan's presses on a tall dome lower the
    #: area above H_th little in every world: sticky-stiff's first delivery is 0.17-0.6)
    distrust_after = 2
    cautious_volume_share = 1.0

    def __init__(self, context: StrategyContext) -> None:
        super().__init__(context)
        self.trusting = self.search
        self.cautious = dataclasses.replace(
            self.search,
            yaw_offsets_rad=(0.0, math.pi),
            reach_m=0.0,
            volume_share=self.cautious_volume_share,
        )
        variants = self._variants(self.model) if self.use_variants else []
        self.models: list[DoughModel] = [self.model, *variants]
        self.errors_m = np.zeros(len(self.models))
        self.scans_compared = 0
        self.promised_m2 = 0.0
        self.delivered_m2 = 0.0
        self.height_errors_m: list[float] = []
        self.lead = 0
        self._last: _Prediction | None = None
        self._pairs: list[ScanPair] = []

    def _variants(self, model: DoughModel) -> list[DoughModel]:
        if not isinstance(model, PhysicalModel):
            return []
        return [
            PhysicalModel(dataclasses.replace(model.dough, **v), model.hand, "variant")
            for v in self.variants
        ]

    # -- what the scans say of the models --------------------------------------------------------

    @property
    def delivery(self) -> float:
        """Delivered over promised, summed over the episode's scans (with the prior)."""
        return (self.delivered_m2 + self.prior_m2) / (self.promised_m2 + self.prior_m2)

    def weights(self) -> np.ndarray:
        """Each member's weight: equal among those within ``keep_within`` of the best."""
        if self.scans_compared == 0:
            return np.full(len(self.models), 1.0 / len(self.models))
        kept = self.errors_m <= self.errors_m.min() * (1.0 + self.keep_within)
        return kept / kept.sum()

    def per_scan(self) -> int:
        """The most presses to plan before the next scan, after what the scans delivered."""
        if not self.adapt_commit:
            return self.max_per_scan
        share = min(1.0, self.delivery / self.commit_below)
        return max(1, min(self.max_per_scan, round(self.max_per_scan * share)))

    def height_error(self) -> float:
        """The height error of one press: the measured one where it is larger than mpc's."""
        if not self.height_errors_m or not self.adapt_trust:
            return self.height_error_m
        return max(self.height_error_m, float(np.mean(self.height_errors_m)))

    def compare(self, seen_m: np.ndarray) -> None:
        """Score the last plan's prediction of this scan: each member, the promise, the top."""
        last = self._last
        if last is None or not last.presses:
            return
        foot = (last.before_m > FOOTPRINT_M) | (seen_m > FOOTPRINT_M)
        for k, predicted in enumerate(last.members_m):
            f = foot | (predicted > FOOTPRINT_M)
            self.errors_m[k] += float(np.abs(predicted[f] - seen_m[f]).mean()) if f.any() else 0.0
        self.scans_compared += 1
        cell, th = self.model.params.cell_m, self.context.height_threshold_m
        lead = last.members_m[self.lead]
        before = area_above_m2(last.before_m, cell, th)
        self.promised_m2 += before - area_above_m2(lead, cell, th)
        self.delivered_m2 += before - area_above_m2(seen_m, cell, th)
        self.height_errors_m.append(
            abs(float(lead.max()) - float(seen_m.max())) / math.sqrt(len(last.presses))
        )

    # -- planning ----------------------------------------------------------------------------------

    def twin(self, state: DoughState) -> Dough:
        """The ensemble's twin of the scan, the best-predicting member first."""
        seen = self.model.from_cloud(state.cloud.points_m).h_m
        weights = self.weights()
        order = [self.lead, *(k for k in range(len(self.models)) if k != self.lead)]
        members = [self.models[k].from_map(seen) for k in order if weights[k] > 0.0]
        w = np.array([weights[k] for k in order if weights[k] > 0.0])
        return EnsembleDough(members, w / w.sum(), self.kappa)

    def batch(self, dough: Dough, presses: list[Press], target_m: float) -> list[Trial | None]:
        """The candidates scored over the ensemble (``ensemble_batch``)."""
        return ensemble_batch(dough, presses, target_m)

    def trusted(self, twin: Dough, planned: int, target_m: float) -> bool:
        """Whether to plan on: the measured height error, the presses the delivery allows."""
        if planned >= self.per_scan():
            return False
        return twin.height_m() > target_m + self.height_error() * math.sqrt(planned)

    def plan(self, state: DoughState, rng: np.random.Generator) -> list[PressPoint]:
        """Compare the last plan with this scan, reweigh the models, and plan as mpc does."""
        seen = self.model.from_cloud(state.cloud.points_m).h_m
        self.compare(seen)
        if self.scans_compared:
            self.lead = int(np.argmin(self.errors_m))
            if self.refit_lead:
                self.refit(seen)
        trusted = self.scans_compared < self.distrust_after or self.delivery >= self.distrust_below
        self.search = self.trusting if trusted else self.cautious
        twin = self.twin(state)
        assert isinstance(twin, EnsembleDough)
        order = [self.lead, *(k for k in range(len(self.models)) if k != self.lead)]
        kept = [k for k in order if self.weights()[k] > 0.0]
        plan = self.plan_on(twin, state)
        # the twin is left pressed with the plan: each member's prediction of the next scan
        predicted = {k: m.h_m.copy() for k, m in zip(kept, twin.members, strict=True)}
        members_m = []
        for k, model in enumerate(self.models):
            if k not in predicted:  # no weight now: predicted on its own, to be weighed again
                other = model.from_map(seen)
                for p in plan:
                    try:
                        other.press(p.xy_m, p.yaw_rad)
                    except InputError:
                        break
                predicted[k] = other.h_m
            members_m.append(predicted[k])
        searched = all(p.source == self.name for p in plan)
        presses = tuple((p.xy_m, p.yaw_rad) for p in plan)
        self._last = _Prediction(seen, presses, members_m) if searched else None
        return plan

    def refit(self, seen_m: np.ndarray) -> None:
        """Refit the leading member on the episode's last scan pairs (``refit_lead``)."""
        from pinsa.learning.fit import ScanPair, refit_online  # scipy, only when chosen

        last, lead = self._last, self.models[self.lead]
        if last is None or not last.presses or not isinstance(lead, PhysicalModel):
            return
        self._pairs.append(ScanPair(last.before_m, last.presses, seen_m))
        self.models[self.lead] = refit_online(
            lead, self._pairs[-self.window :], self.max_evaluations
        )
