"""The twin planners on a state seen by a perfect camera (the dough's cell centres)."""

from __future__ import annotations

import numpy as np
import pytest

from pinsa.dough.heightfield import Dough, DoughParams
from pinsa.perception import measure
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.types import DoughCloud, Plane

CTX = StrategyContext(workspace_m=(-0.19, 0.19, -0.19, 0.19))


def perfect_scan(dough: Dough):
    yy, xx = np.meshgrid(dough.y_m, dough.x_m, indexing="ij")
    keep = dough.h_m > 0.003
    pts = np.column_stack([xx[keep], yy[keep], dough.h_m[keep]])
    return measure(DoughCloud(pts, Plane((0.0, 0.0, 1.0), 0.0), len(pts)))


@pytest.fixture(scope="module")
def dough():
    return Dough.random(DoughParams(), np.random.default_rng(3))


def test_twin_greedy_plans_several_presses_starting_at_the_highest_point(dough):
    state = perfect_scan(dough)
    strat = make_strategy("twin-greedy", CTX)
    plan = strat.plan(state, np.random.default_rng(0))
    assert 2 <= len(plan) <= strat.max_per_scan  # type: ignore[attr-defined]
    assert plan[0].xy_m == state.highest_xy_m
    # later presses are where the *model* says the dough is tallest after the earlier ones
    twin = strat.twin(state)  # type: ignore[attr-defined]
    twin.press(plan[0].xy_m, plan[0].yaw_rad)
    assert plan[1].xy_m == twin.highest_xy_m()
    assert len({p.xy_m for p in plan}) == len(plan)


def test_twin_stops_planning_once_the_model_is_flat():
    flat = Dough(np.zeros(DoughParams().grid_shape()), DoughParams())
    # a small ramp just over H_th, tallest at its +x end: the hand, which lies behind its
    # fingertip (towards -x for this spine), covers all of it in one press
    flat.h_m[95:105, 85:101] = np.linspace(0.020, 0.027, 16)
    plan = make_strategy("twin-greedy", CTX).plan(perfect_scan(flat), np.random.default_rng(0))
    assert len(plan) == 1


def test_twin_search_leaves_no_more_excess_than_greedy_on_the_model(dough):
    state = perfect_scan(dough)
    search = make_strategy("twin-search", CTX)
    twin = search.twin(state)  # type: ignore[attr-defined]
    th = CTX.height_threshold_m

    def excess_after(xy):
        trial = twin.copy()
        trial.press(xy, state.yaw_rad)
        return np.clip(trial.h_m - th, 0, None).sum()

    chosen = search.choose(twin, state.yaw_rad)  # type: ignore[attr-defined]
    assert excess_after(chosen) <= excess_after(twin.highest_xy_m())
    cands = search.candidate_points(twin)  # type: ignore[attr-defined]
    assert len(cands) > 3
    d = np.hypot(*(np.array(cands)[:, None, :] - np.array(cands)[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(len(cands), 1)].min() >= search.spacing_m  # type: ignore[attr-defined]
