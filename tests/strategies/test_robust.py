"""mpc-robust: mpc's search over several models, weighted by the scans, committing by its error."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from planning import TH, WORKSPACE, context, seeded_dough, state_of

from pinsa.config import StationConfig, model_station
from pinsa.dough import Dough, DoughParams
from pinsa.dough.heightfield import press_batch
from pinsa.dough.model import PhysicalModel
from pinsa.dough.promise import area_above_m2
from pinsa.names import strategies_taking_dough_model, strategy_spec
from pinsa.run import run_on_station
from pinsa.strategies import make_strategy
from pinsa.strategies.mpc import MPC, SearchSettings, candidate_presses
from pinsa.strategies.robust import VARIANTS, EnsembleDough, RobustMPC, ensemble_batch
from pinsa.types import DoughState


def test_it_is_registered_like_every_strategy_and_takes_a_dough_model():
    assert strategy_spec("mpc-robust").entry == "pinsa.strategies.robust:RobustMPC"
    assert "mpc-robust" in strategies_taking_dough_model()
    strategy = make_strategy("mpc-robust", context())
    assert isinstance(strategy, RobustMPC) and isinstance(strategy, MPC)
    assert strategy.name == "mpc-robust"
    # the station's model first, then one variant of its physics per VARIANTS entry
    assert len(strategy.models) == 1 + len(VARIANTS)
    assert strategy.models[0] == PhysicalModel()


def test_an_ensemble_presses_every_member_alike_and_copies_them_all():
    dough = seeded_dough(0)
    soft = PhysicalModel(dataclasses.replace(DoughParams(), axial_flow=0.3))
    ens = EnsembleDough([dough.copy(), soft.from_map(dough.h_m)], np.array([0.5, 0.5]), 1.0)
    twin = ens.copy()
    xy = dough.highest_xy_m()
    twin.press(xy, 0.0)
    alone = [dough.copy(), soft.from_map(dough.h_m)]
    for d in alone:
        d.press(xy, 0.0)
    for m, d in zip(twin.members, alone, strict=True):
        assert np.array_equal(m.h_m, d.h_m)
    assert twin.h_m is twin.members[0].h_m
    assert np.array_equal(ens.h_m, dough.h_m)  # the original is untouched
    # scored pessimistically: the mean of the tops plus one deviation, never below the mean
    tops = np.array([d.height_m() for d in alone])
    assert twin.height_m() == pytest.approx(tops.mean() + tops.std())


def test_a_one_member_ensemble_scores_as_press_batch():
    dough = seeded_dough(1)
    presses = candidate_presses(dough, TH, SearchSettings())
    ens = EnsembleDough([dough.copy()], np.array([1.0]), 1.0)
    for a, b in zip(ensemble_batch(ens, presses, TH), press_batch(dough, presses, TH), strict=True):
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert (a.cells_above, a.height_m) == (b.cells_above, b.height_m)


@pytest.mark.parametrize("seed", [0, 3])
def test_it_plans_valid_presses_that_flatten(seed):
    dough = seeded_dough(seed)
    strategy = make_strategy("mpc-robust", context())
    plan = strategy.safe_plan(state_of(dough), np.random.default_rng(0))
    assert 1 <= len(plan) <= StationConfig().planner.max_per_scan
    x0, x1, y0, y1 = WORKSPACE
    for p in plan:
        assert all(math.isfinite(v) for v in (*p.xy_m, p.yaw_rad))
        assert x0 <= p.xy_m[0] <= x1 and y0 <= p.xy_m[1] <= y1
    pressed = dough.copy()
    for p in plan:
        pressed.press(p.xy_m, p.yaw_rad)
    assert area_above_m2(pressed.h_m, 0.002, TH) < area_above_m2(dough.h_m, 0.002, TH)


def test_the_same_seed_gives_the_same_episode():
    base = model_station(StationConfig())
    config = base.replace(task=dataclasses.replace(base.task, max_presses=8))
    a = run_on_station(config, "mpc-robust", 2)
    b = run_on_station(config, "mpc-robust", 2)
    presses = [[(p.xy_m, p.yaw_rad) for p in s.presses] for s in a.episode.scans]
    assert presses == [[(p.xy_m, p.yaw_rad) for p in s.presses] for s in b.episode.scans]
    assert a.episode.presses > 0 and len(a.episode.scans) > 1


def _second_plan(
    world_of, adapt_commit: bool = False, refit: bool = False, distrust_below: float = 0.0
) -> tuple[RobustMPC, DoughState, list]:
    """mpc-robust's plan from the scan after its first plan was pressed by ``world_of``.

    The dough is a tall one (seed 0 at 1.3x), so the second plan is not cut short by the twin
    reaching the target.
    """
    dough = seeded_dough(0)
    dough.h_m *= 1.3
    robust = make_strategy("mpc-robust", context())
    assert isinstance(robust, RobustMPC)
    robust.adapt_commit = adapt_commit
    robust.refit_lead = refit
    robust.distrust_below = distrust_below
    robust.distrust_after = 1
    rng = np.random.default_rng(0)
    first = robust.plan(state_of(dough), rng)
    model = dough.copy()
    for p in first:
        model.press(p.xy_m, p.yaw_rad)
    state = state_of(world_of(dough, model))
    return robust, state, robust.plan(state, rng)


def _half(before: Dough, model: Dough) -> Dough:
    """A world that moves every cell half as far as the model does: half the promise."""
    return Dough(0.5 * (before.h_m + model.h_m))


def test_on_a_world_delivering_half_the_promise_the_online_estimate_says_so():
    robust, _, _ = _second_plan(_half)
    assert robust.delivery < 0.6
    assert robust.height_error() > robust.height_error_m  # a plan is trusted less
    # the scans gave the lead to the member that springs back more (it did less, as the world)
    lead = robust.models[robust.lead]
    assert isinstance(lead, PhysicalModel) and lead.dough.spring_back > DoughParams().spring_back
    assert robust.per_scan() == robust.max_per_scan  # adapt_commit is off by default


def test_with_adapt_commit_it_then_commits_fewer_presses_a_scan_than_mpc():
    robust, state, second = _second_plan(_half, adapt_commit=True)
    assert robust.per_scan() < robust.max_per_scan
    mpc = make_strategy("mpc", context())
    assert len(second) <= robust.per_scan() < len(mpc.plan(state, np.random.default_rng(0)))


def test_on_a_world_that_is_the_model_it_commits_as_mpc_does():
    robust, _, _ = _second_plan(lambda before, model: model, adapt_commit=True)
    assert robust.delivery > 0.85
    assert robust.per_scan() >= robust.max_per_scan - 1
    assert robust.lead == 0  # the shipped physics predicted its own presses best


def test_refit_lead_refits_the_leading_member_on_the_scans():
    robust, _, _ = _second_plan(_half)
    before = robust.models[robust.lead]
    refitting, _, _ = _second_plan(_half, refit=True)
    after = refitting.models[refitting.lead]
    assert isinstance(after, PhysicalModel) and after != before and after.label == "online"


def test_a_model_it_distrusts_plans_with_twin_search_s_candidates():
    robust, _, second = _second_plan(_half, distrust_below=0.9)
    assert robust.search is robust.cautious and second
    assert robust.cautious.yaw_offsets_rad == (0.0, math.pi) and robust.cautious.reach_m == 0.0
    trusting, _, _ = _second_plan(lambda before, model: model, distrust_below=0.5)
    assert trusting.search is trusting.trusting
