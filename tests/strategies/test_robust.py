"""mpc-robust: mpc's search over several models, weighted by the scans, committing by its error."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pinsa.config import StationConfig, model_station
from pinsa.dough import Dough, DoughParams
from pinsa.dough.heightfield import press_batch
from pinsa.dough.model import PhysicalModel
from pinsa.dough.promise import area_above_m2
from pinsa.names import strategies_taking_dough_model, strategy_spec
from pinsa.perception.measure import measure
from pinsa.run import run_on_station
from pinsa.sim.model import field_cloud
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.strategies.mpc import MPC, SearchSettings, candidate_presses
from pinsa.strategies.robust import VARIANTS, EnsembleDough, RobustMPC, ensemble_batch
from pinsa.types import DoughState

TH = 0.025
WORKSPACE = (-0.17, 0.17, -0.17, 0.17)


def _dough(seed: int) -> Dough:
    return Dough.random(DoughParams(), np.random.default_rng(seed))


def _state(dough: Dough) -> DoughState:
    return measure(field_cloud(dough, 0.003))


def _context() -> StrategyContext:
    return StrategyContext(workspace_m=WORKSPACE, height_threshold_m=TH)


def test_it_is_registered_like_every_strategy_and_takes_a_dough_model():
    assert strategy_spec("mpc-robust").entry == "pinsa.strategies.robust:RobustMPC"
    assert "mpc-robust" in strategies_taking_dough_model()
    strategy = make_strategy("mpc-robust", _context())
    assert isinstance(strategy, RobustMPC) and isinstance(strategy, MPC)
    assert strategy.name == "mpc-robust"
    # the station's model first, then one variant of its physics per VARIANTS entry
    assert len(strategy.models) == 1 + len(VARIANTS)
    assert strategy.models[0] == PhysicalModel()


def test_an_ensemble_presses_every_member_alike_and_copies_them_all():
    dough = _dough(0)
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
    dough = _dough(1)
    presses = candidate_presses(dough, TH, SearchSettings())
    ens = EnsembleDough([dough.copy()], np.array([1.0]), 1.0)
    for a, b in zip(ensemble_batch(ens, presses, TH), press_batch(dough, presses, TH), strict=True):
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert (a.cells_above, a.height_m) == (b.cells_above, b.height_m)


@pytest.mark.parametrize("seed", [0, 3])
def test_it_plans_valid_presses_that_flatten(seed):
    dough = _dough(seed)
    strategy = make_strategy("mpc-robust", _context())
    plan = strategy.safe_plan(_state(dough), np.random.default_rng(0))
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
    config = model_station(StationConfig())
    a = run_on_station(config, "mpc-robust", 2)
    b = run_on_station(config, "mpc-robust", 2)
    presses = [[(p.xy_m, p.yaw_rad) for p in s.presses] for s in a.episode.scans]
    assert presses == [[(p.xy_m, p.yaw_rad) for p in s.presses] for s in b.episode.scans]
    assert a.episode.outcome == "flat" and a.true_flat


def test_a_world_delivering_half_the_promise_gets_fewer_presses_a_scan_than_mpc():
    dough = _dough(0)
    robust = make_strategy("mpc-robust", _context())
    assert isinstance(robust, RobustMPC)
    rng = np.random.default_rng(0)
    first = robust.plan(_state(dough), rng)
    # the world moves every cell half as far as the model does: half the promise delivered
    model = dough.copy()
    for p in first:
        model.press(p.xy_m, p.yaw_rad)
    world = Dough(0.5 * (dough.h_m + model.h_m))
    state = _state(world)
    second = robust.plan(state, rng)
    assert robust.delivery < 0.75
    mpc = make_strategy("mpc", _context())
    assert len(second) < len(mpc.plan(state, rng))


def test_on_a_world_that_is_the_model_it_commits_as_mpc_does():
    dough = _dough(0)
    robust = make_strategy("mpc-robust", _context())
    assert isinstance(robust, RobustMPC)
    rng = np.random.default_rng(0)
    first = robust.plan(_state(dough), rng)
    for p in first:
        dough.press(p.xy_m, p.yaw_rad)
    robust.plan(_state(dough), rng)
    assert robust.delivery > 0.85
    assert robust.per_scan() >= robust.max_per_scan - 1
    assert robust.lead == 0  # the shipped physics predicted its own presses best
