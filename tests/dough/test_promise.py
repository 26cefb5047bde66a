"""What the planner's model promised for each press against what the world delivered."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from pinsa.config import StationConfig, TaskConfig, model_station, with_options
from pinsa.dough import Dough, DoughParams
from pinsa.dough.model import PhysicalModel
from pinsa.dough.promise import PromiseAudit, area_above_m2, audited_press
from pinsa.dough.world import WORLDS, WorldDough
from pinsa.run import episode_to_dict, run_on_station

TH = TaskConfig().height_threshold_m


def _station(world: str = "default", presses: int = 40) -> StationConfig:
    config = with_options(model_station(StationConfig()), world, None)
    return config.replace(task=dataclasses.replace(config.task, max_presses=presses))


def test_area_above_counts_the_cells_above_the_level():
    h = np.zeros((4, 4))
    h[1, 1:3] = 0.03
    assert area_above_m2(h, 0.002, TH) == pytest.approx(2 * 0.002**2)


def test_a_press_that_is_the_models_promises_what_it_delivers():
    truth = Dough.random(DoughParams(), np.random.default_rng(2))
    audit = PromiseAudit(PhysicalModel(), TH)
    for _ in range(3):
        audited_press(truth, truth.highest_xy_m(), 0.3, audit)
    assert len(audit.presses) == 3
    assert all(p.promised_m2 == p.delivered_m2 for p in audit.presses)
    assert audit.ratio == 1.0


def test_a_stiffer_world_delivers_less_than_the_model_promises():
    rng = np.random.default_rng(2)
    truth = WorldDough.random(WORLDS["sticky-stiff"].config, DoughParams(), rng)
    audit = PromiseAudit(PhysicalModel(), TH)
    for _ in range(3):
        audited_press(truth, truth.highest_xy_m(), 0.0, audit)
    assert audit.ratio > 1.1


@pytest.mark.parametrize("strategy", ["greedy", "mpc", "twin-search"])
def test_on_the_default_world_every_planner_gets_what_it_was_promised(strategy):
    run = run_on_station(_station(presses=12), strategy, 1)
    assert len(run.promises) == run.episode.presses > 0
    assert run.promised_m2 > 0.0
    assert run.promise_ratio == pytest.approx(1.0, abs=1e-9)
    doc = episode_to_dict(run)["truth"]["promise"]
    assert len(doc["per_press"]) == run.episode.presses
    assert doc["ratio"] == pytest.approx(1.0, abs=1e-9)
    json.dumps(doc, allow_nan=False)


def test_on_another_world_the_promise_differs():
    run = run_on_station(_station("sticky-stiff", presses=12), "mpc", 1)
    assert len(run.promises) == run.episode.presses > 0
    assert math.isfinite(run.promise_ratio) and abs(run.promise_ratio - 1.0) > 0.05


def test_the_audit_presses_the_model_the_strategy_was_given():
    stiff = dataclasses.replace(DoughParams(), spring_back=0.3)
    run = run_on_station(_station(presses=6), "mpc", 1, dough_model=stiff)
    # the world is the shipped physics; the planner's model springs back more: it under-rates
    assert run.promise_ratio < 0.95


def test_the_simulated_arm_reports_the_promise_of_the_presses_it_made(need_gl):
    from pinsa.run import simulate_episode

    base = StationConfig()
    config = base.replace(
        camera=dataclasses.replace(base.camera, renderer="fast"),
        task=dataclasses.replace(base.task, max_presses=3),
    )
    run = simulate_episode(config, "mpc", 0)
    assert len(run.promises) == 3
    assert run.promise_ratio == pytest.approx(1.0, abs=1e-9)


def test_a_bench_row_carries_the_episodes_promise(tmp_path):
    from pinsa.bench.table1 import EpisodeSpec, promise_ratio, run_spec, table1_markdown
    from pinsa.config import to_toml

    station = tmp_path / "model.toml"
    station.write_text(to_toml(_station("sticky-stiff", presses=8)), encoding="utf-8")
    row = run_spec(EpisodeSpec("greedy", 1, "paper", str(station), None, None))
    assert row.promised_m2 > 0.0 and row.delivered_m2 > 0.0
    assert row.promise_ratio == promise_ratio([row]) != 1.0
    md = table1_markdown((row,), ("greedy",))
    assert "promised/delivered" in md.splitlines()[0]
    assert f"| {row.promise_ratio:.2f} |" in md


def test_a_truth_on_a_wider_grid_than_the_models_is_pressed_without_a_promise():
    # the dough_pushed fault widens the simulator's grid in y: the model cannot take that map,
    # and the press on the truth must go on as it would without the audit
    wide = dataclasses.replace(DoughParams(), grid_extent_m=(-0.2, 0.2, -0.24, 0.24))
    truth = Dough.random(wide, np.random.default_rng(2))
    plain = truth.copy()
    audit = PromiseAudit(PhysicalModel(), TH)
    audited_press(truth, truth.highest_xy_m(), 0.3, audit)
    plain.press(plain.highest_xy_m(), 0.3)
    np.testing.assert_array_equal(truth.h_m, plain.h_m)
    assert math.isnan(audit.presses[0].promised_m2) and audit.presses[0].delivered_m2 >= 0.0
    assert math.isnan(audit.ratio)
