"""Each strategy's plan on hand-made states."""

from __future__ import annotations

import numpy as np
import pytest

from fakes import make_state
from pinsa.errors import InputError
from pinsa.strategies import StrategyContext, known_strategies, make_strategy
from pinsa.strategies.base import clip_to_workspace
from pinsa.types import DoughCloud, DoughState, Plane, PressPoint

CTX = StrategyContext(workspace_m=(-0.19, 0.19, -0.19, 0.19))


def oblong_state(length_m=0.16, width_m=0.08, yaw_rad=0.5, centre=(0.02, -0.01)) -> DoughState:
    """An elliptical footprint along ``yaw_rad``, sampled on a 2 mm grid."""
    g = np.arange(-0.1, 0.1, 0.002)
    uu, vv = np.meshgrid(g, g)
    inside = (uu / (length_m / 2)) ** 2 + (vv / (width_m / 2)) ** 2 <= 1.0
    u, v = uu[inside], vv[inside]
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    x, y = centre[0] + c * u - s * v, centre[1] + s * u + c * v
    pts = np.column_stack([x, y, np.full(x.size, 0.03)])
    cloud = DoughCloud(pts, Plane((0.0, 0.0, 1.0), 0.0), len(pts))
    return DoughState(0.04, (float(x[0]), float(y[0])), centre, (c, s), len(pts), cloud)


def test_registry_lists_the_papers_four_and_rejects_unknown_names():
    assert {"greedy", "nn-greedy", "human-like", "greedy-random"} <= set(known_strategies())
    with pytest.raises(InputError, match="known: greedy"):
        make_strategy("gredy", CTX)


def test_greedy_presses_the_highest_point_along_the_spine():
    state = oblong_state()
    plan = make_strategy("greedy", CTX).plan(state, np.random.default_rng(0))
    assert len(plan) == 1
    assert plan[0].xy_m == state.highest_xy_m
    assert plan[0].yaw_rad == pytest.approx(0.5)


def test_human_like_points_lie_on_the_axis_2cm_apart_within_jitter():
    state = oblong_state(length_m=0.16)
    strat = make_strategy("human-like", CTX)
    base = strat.spine_points(state)  # type: ignore[attr-defined]
    axis = np.array(state.axis_xy)
    rel = base - np.array(state.centroid_xy_m)
    # on the axis through the centroid
    np.testing.assert_allclose(rel @ np.array([-axis[1], axis[0]]), 0.0, atol=1e-12)
    steps = np.diff(rel @ axis)
    np.testing.assert_allclose(steps, 0.02, atol=1e-12)
    assert len(base) == 7  # floor(0.16 m extent / 2 cm) minus the grid's half-cell edges
    plan = strat.plan(state, np.random.default_rng(1))
    offsets = np.array([p.xy_m for p in plan]) - base
    along = offsets @ axis
    across = offsets @ np.array([-axis[1], axis[0]])
    # within the pressing areas: 2 cm along the spine, half the half-width (4 cm) across it
    assert np.all(np.abs(along) <= 0.01) and np.all(np.abs(across) <= 0.02 + 1e-9)
    assert np.abs(across).max() > 0.005  # the areas are really used, not just the spine
    assert all(p.source == "spine" for p in plan)


def test_greedy_random_second_point_lies_on_the_dough():
    state = oblong_state()
    strat = make_strategy("greedy-random", CTX)
    rng = np.random.default_rng(2)
    pts = np.array([strat.plan(state, rng)[1].xy_m for _ in range(300)])
    c, s = state.axis_xy
    rel = pts - np.array(state.centroid_xy_m)
    u, v = rel @ np.array([c, s]), rel @ np.array([-s, c])
    # inside the ellipse, allowing one 5 mm footprint cell of slack at the rim
    assert np.all((u / 0.085) ** 2 + (v / 0.045) ** 2 <= 1.0)
    assert u.std() > 0.03  # spread over the dough, not stuck at one spot


def test_nn_greedy_without_a_model_says_how_to_get_one():
    with pytest.raises(InputError, match="pinsa train"):
        make_strategy("nn-greedy", CTX)


def test_clipping_moves_points_into_the_workspace_and_keeps_nan_for_the_envelope():
    p = clip_to_workspace(PressPoint((0.3, -0.25), 0.0), CTX.workspace_m)
    assert p.xy_m == (0.19, -0.19) and "clipped" in p.note
    inside = PressPoint((0.0, 0.1), 0.0)
    assert clip_to_workspace(inside, CTX.workspace_m) is inside
    nan = clip_to_workspace(PressPoint((float("nan"), 0.0), 0.0), CTX.workspace_m)
    assert np.isnan(nan.xy_m[0])


def test_safe_plan_clips_every_point():
    state = make_state(0.05, highest=(0.5, 0.0))
    plan = make_strategy("greedy", CTX).safe_plan(state, np.random.default_rng(0))
    assert plan[0].xy_m == (0.19, 0.0)
