"""Fig. 6: the red areas are where each strategy's presses really land, and only drawn if any."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.path import Path as PolyPath

from pinsa.bench.table1 import pressing_areas, pressing_areas_figure, pressing_areas_png
from pinsa.config import StationConfig
from pinsa.loop import PressRecord
from pinsa.plotting import pyplot
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.strategies.greedy import random_footprint_point
from pinsa.types import DoughCloud, DoughState, Plane

CONFIG = StationConfig()
CTX = StrategyContext(workspace_m=CONFIG.board.workspace_m)


def oblong(yaw_rad: float = 0.5, length_m: float = 0.16, width_m: float = 0.09) -> DoughState:
    """An elliptical footprint along ``yaw_rad`` (a dough whose spine is not axis-aligned)."""
    g = np.arange(-0.1, 0.1, 0.002)
    uu, vv = np.meshgrid(g, g)
    inside = (uu / (length_m / 2)) ** 2 + (vv / (width_m / 2)) ** 2 <= 1.0
    u, v = uu[inside], vv[inside]
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    x, y = 0.01 + c * u - s * v, -0.01 + s * u + c * v
    pts = np.column_stack([x, y, np.full(x.size, 0.03)])
    cloud = DoughCloud(pts, Plane((0.0, 0.0, 1.0), 0.0), len(pts))
    return DoughState(0.04, (float(x[0]), float(y[0])), (0.01, -0.01), (c, s), len(pts), cloud)


def inside_any(xy, polygons) -> bool:
    return any(PolyPath(p).contains_point(xy, radius=1e-9) for p in polygons)


def episode_of(strategy: str, state: DoughState, seed: int = 0):
    """A stand-in for a loop Episode: the first scan's state and the presses planned from it."""
    plan = make_strategy(strategy, CTX).safe_plan(state, np.random.default_rng(seed))
    presses = tuple(PressRecord(p.xy_m, p.yaw_rad, p.source, p.note, True, 1.0) for p in plan)
    return SimpleNamespace(strategy=strategy, scans=[SimpleNamespace(state=state, presses=presses)])


@pytest.mark.parametrize("yaw", [0.0, 0.5, 1.2, -2.4])
def test_every_human_like_press_lands_in_its_own_drawn_area(yaw):
    state = oblong(yaw)
    areas = pressing_areas("human-like", state, CONFIG)
    hl = make_strategy("human-like", CTX)
    for seed in range(40):
        plan = hl.plan(state, np.random.default_rng(seed))
        assert len(plan) == len(areas)
        for press, area in zip(plan, areas, strict=True):
            assert PolyPath(area).contains_point(press.xy_m, radius=1e-9), (seed, press.xy_m)


def test_the_human_like_areas_turn_with_the_spine_not_with_the_board():
    state = oblong(0.5)
    areas = pressing_areas("human-like", state, CONFIG)
    axis = np.asarray(state.axis_xy)
    for area in areas:
        along, across = area[1] - area[0], area[2] - area[1]
        assert np.allclose(along / np.linalg.norm(along), axis)
        assert abs(float(across @ axis)) < 1e-12
        assert np.linalg.norm(along) == pytest.approx(0.02)  # 2 cm along the spine
    # what the figure used to draw: 2 cm squares on the board's axes, which presses leave
    hl = make_strategy("human-like", CTX)
    base = hl.spine_points(state)
    outside = 0
    for seed in range(20):
        for press, centre in zip(hl.plan(state, np.random.default_rng(seed)), base, strict=True):
            outside += bool(np.any(np.abs(np.asarray(press.xy_m) - centre) > 0.01))
    assert outside > 0


def test_greedy_randoms_random_press_lands_in_a_drawn_footprint_cell():
    state = oblong(0.3)
    cells = pressing_areas("greedy-random", state, CONFIG)
    assert len(cells) > 100
    rng = np.random.default_rng(0)
    for _ in range(200):
        assert inside_any(random_footprint_point(state, rng), cells)


@pytest.mark.parametrize("strategy", ["greedy", "twin-greedy"])
def test_strategies_that_press_determined_points_have_no_areas_and_no_red_promise(strategy):
    state = oblong(0.5)
    assert pressing_areas(strategy, state, CONFIG) == []
    fig = pressing_areas_figure(episode_of(strategy, state), CONFIG)
    (ax,) = fig.axes
    assert "red" not in ax.get_title()
    assert not any(isinstance(c, PolyCollection) for c in ax.collections)
    pyplot().close(fig)


@pytest.mark.parametrize("strategy", ["human-like", "greedy-random"])
def test_the_figure_draws_the_areas_its_title_promises_around_every_press(strategy):
    state = oblong(0.7)
    episode = episode_of(strategy, state, seed=3)
    fig = pressing_areas_figure(episode, CONFIG)
    (ax,) = fig.axes
    assert "red" in ax.get_title()
    (drawn,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
    polygons = [p.vertices for p in drawn.get_paths()]
    assert len(polygons) == len(pressing_areas(strategy, state, CONFIG))
    random = [p for p in episode.scans[0].presses if p.source in ("spine", "random")]
    assert random
    for press in random:
        assert inside_any(press.xy_m, polygons)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {p.source for p in episode.scans[0].presses} <= set(labels)  # sources have a legend
    pyplot().close(fig)
    assert pressing_areas_png(episode, CONFIG)[:8] == b"\x89PNG\r\n\x1a\n"
