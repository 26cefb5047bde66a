"""The model-only episode runner, the world's unit box and the fit's objective (fast: no camera)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pinsa.bench.paper_fit import (
    FIT_TARGETS,
    FREE_PARAMETERS,
    STATION_OVER_MODEL,
    HumanLikeAreas,
    World,
    WorldFigures,
    evaluate_world,
    loss,
    make_world_strategy,
    run_model_episode,
    unit_of,
    world_at,
)
from pinsa.config import StationConfig, load_station
from pinsa.dough import Dough
from pinsa.dough.calibration import greedy_presses_to_flat

SEEDS = range(100, 106)


def test_exact_greedy_on_the_model_agrees_with_ground_truth_greedy():
    # without camera noise the runner's Greedy is the paper's rule on the measured state; the
    # ground-truth rule presses the highest cell instead, so single doughs differ, means not much
    world = World()
    ours = [run_model_episode("greedy", s, world, depth_noise_m=0.0) for s in SEEDS]
    truth = [
        greedy_presses_to_flat(Dough.random(world.dough, np.random.default_rng(s), world.hand))
        for s in SEEDS
    ]
    assert all(e.outcome == "flat" for e in ours)
    assert all(e.scans == e.presses + 1 for e in ours)  # one press per scan, a last scan
    assert -1 not in truth
    mean_ours = np.mean([e.presses for e in ours])
    assert abs(mean_ours - np.mean(truth)) <= 0.35 * np.mean(truth)
    assert all(e.final_height_m <= 0.025 for e in ours)


def test_episodes_are_reproducible_and_depend_on_the_seed():
    a = run_model_episode("greedy-random", 101)
    b = run_model_episode("greedy-random", 101)
    assert a == b
    others = {run_model_episode("greedy-random", s).presses for s in (102, 103, 104)}
    assert len(others | {a.presses}) > 1
    assert a.scans * 2 - 2 <= a.presses <= a.scans * 2  # two presses per scan


def test_human_like_areas_reach_the_instance_only():
    from pinsa.strategies.human_like import HumanLike

    areas = HumanLikeAreas(jitter_m=0.0, lateral_fraction=0.0)
    s = make_world_strategy("human-like", World(human_like=areas), StationConfig())
    assert (s.jitter_m, s.lateral_fraction) == (0.0, 0.0)  # type: ignore[attr-defined]
    assert (HumanLike.jitter_m, HumanLike.lateral_fraction) == (0.02, 0.5)
    # areas along the spine only: the same presses whatever the generator draws
    e1 = run_model_episode(s, 100)
    narrow = run_model_episode("human-like", 100, World(human_like=areas))
    assert e1.presses == narrow.presses
    wide = run_model_episode("human-like", 100)
    assert wide != narrow


def test_the_unit_box_maps_back_and_forth_and_every_corner_is_valid():
    u = unit_of(World())
    assert u.shape == (len(FREE_PARAMETERS),)
    assert np.all((u >= 0) & (u <= 1))  # the defaults lie in the box
    back = world_at(u)
    assert back.dough == World().dough and back.hand == World().hand
    assert back.human_like == World().human_like
    for corner in (np.zeros(len(u)), np.ones(len(u))):
        world_at(corner)  # validates DoughParams and HandParams
    with pytest.raises(ValueError, match="unit coordinates"):
        world_at(u[:-1])


def test_a_station_file_of_a_world_loads_as_that_world(tmp_path):
    world = world_at(np.full(len(FREE_PARAMETERS), 0.3))
    path = tmp_path / "station.toml"
    path.write_text(world.station_toml())
    cfg = load_station(path)
    assert cfg.dough == world.dough and cfg.hand == world.hand
    assert cfg.camera == StationConfig().camera
    assert World().station_toml() == ""


def test_the_objective_is_zero_at_the_targets_and_ranks_a_better_world_lower():
    at_target = WorldFigures(30.0, 40.0, 0.73, 0.58)
    assert loss(at_target, station_factor={}) == 0.0
    off = dataclasses.replace(at_target, human_like_presses=44.0)
    assert loss(off, station_factor={}) == pytest.approx(0.01)
    # by default the model's N_a is scaled to the station's before it is compared
    g, h = (STATION_OVER_MODEL[k] for k in ("greedy_presses", "human_like_presses"))
    assert loss(WorldFigures(30.0 / g, 40.0 / h, 0.73, 0.58)) == pytest.approx(0.0, abs=1e-12)
    # measured: pressing along the spine only (no lateral offset) leaves ridges beside it and
    # Human-like needs far more presses than with the default areas; N_a's target is 40
    seeds = (100, 101, 102)
    good = evaluate_world(World(), seeds=seeds, fig3_chunks=1)
    bad = evaluate_world(
        World(human_like=HumanLikeAreas(jitter_m=0.0, lateral_fraction=0.0)),
        seeds=seeds,
        fig3_chunks=1,
    )
    assert good.fig3_presses > 20 and -1 <= good.r_area <= 1
    assert bad.human_like_presses > good.human_like_presses
    assert loss(bad) > loss(good)
    assert set(FIT_TARGETS) == {"greedy_presses", "human_like_presses", "r_area", "r_depth"}


def test_a_tiny_fit_is_deterministic_and_never_worse_than_the_defaults():
    from pinsa.bench.paper_fit import fit_world

    kw = dict(
        seeds=(100,),
        screen=2,
        screen_seeds=1,
        screen_fig3_chunks=1,
        finalists=1,
        polish=0,
        workers=1,
        fig3_chunks=1,
    )
    a = fit_world(**kw)
    b = fit_world(**kw)
    assert [e.phase for e in a.evaluations] == ["default", "screen", "screen", "finalist"]
    assert a.world == b.world and a.loss == b.loss
    assert a.loss <= a.default_loss
    assert a.loss == loss(a.figures)
