"""--world on run, bench and collect; pinsa worlds; the online twin planner."""

from __future__ import annotations

import json

import pytest

from pinsa.cli import main
from pinsa.dough.world import WORLDS
from pinsa.learning.collect import CollectJob, run_collect
from pinsa.learning.dataset import load_dataset


def test_pinsa_worlds_lists_each_world_on_one_line(capsys):
    assert main(["worlds"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(WORLDS)


def test_an_unknown_world_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["run", "--world", "mars", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "no such world" in err and "sticky-stiff" in err and err.count("\n") == 1


def test_a_run_in_another_world_differs_from_the_default_one(tmp_path, capsys):
    heights = {}
    for world in ("default", "sticky-stiff"):
        out = tmp_path / world
        args = ["run", "--world", world, "--max-presses", "3", "--out", str(out), "--quiet"]
        main(args)
        assert f"world {world}" in capsys.readouterr().out
        heights[world] = json.loads((out / "episode.json").read_text())["final_height_m"]
    assert heights["default"] != heights["sticky-stiff"]


def test_the_online_planner_runs_on_a_varied_dough(tmp_path, capsys):
    out = tmp_path / "o"
    args = ["run", "--strategy", "twin-search-online", "--world", "varied", "--seed", "2"]
    code = main([*args, "--max-presses", "8", "--out", str(out), "--quiet"])
    assert code in (0, 10)
    episode = json.loads((out / "episode.json").read_text())
    assert episode["presses"] >= 1 and episode["scans"] >= 2


def test_the_online_planner_refits_its_model_on_the_scan_after_a_plan():
    import numpy as np

    from pinsa.dough import Dough, DoughParams
    from pinsa.perception.measure import measure
    from pinsa.sim.model import field_cloud
    from pinsa.strategies.base import StrategyContext, make_strategy

    true = DoughParams(spring_back=0.45)
    dough = Dough.random(true, np.random.default_rng(4))
    strategy = make_strategy("twin-search-online", StrategyContext((-0.2, 0.2, -0.2, 0.2)))
    rng = np.random.default_rng(0)
    for _ in range(2):
        state = measure(field_cloud(dough, 0.003))
        for p in strategy.safe_plan(state, rng):
            dough.press(p.xy_m, p.yaw_rad)
    model = strategy.model.dough  # type: ignore[attr-defined]
    assert model.spring_back != DoughParams().spring_back


def test_a_collection_records_its_world(tmp_path):
    out = tmp_path / "d.h5"
    run_collect(CollectJob(out_path=out, presses=5, backend="model", world="creep"))
    station = json.loads(load_dataset(out).meta.station_json)
    assert station["world"]["creep_slope"] == WORLDS["creep"].config.creep_slope


def test_bench_runs_in_a_world_and_does_not_reuse_another_worlds_rows(tmp_path, capsys):
    out = tmp_path / "b"
    base = ["bench", "--strategies", "greedy", "--seeds", "1", "--workers", "1", "--quiet"]
    assert main([*base, "--world", "creep", "--out", str(out)]) == 0
    assert "--world creep" not in capsys.readouterr().err
    code = main([*base, "--world", "varied", "--out", str(out), "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and "settings" in err


@pytest.mark.parametrize("verb", ["run", "bench", "collect"])
def test_every_verb_that_makes_a_dough_takes_world(verb, capsys):
    with pytest.raises(SystemExit):
        main([verb, "--help"])
    assert "--world" in capsys.readouterr().out
