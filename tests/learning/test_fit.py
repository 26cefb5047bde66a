"""Identifying the dough model from presses: maps, splits, k-step errors, the fit, pinsa fit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pinsa.cli import main
from pinsa.config import ConfigError
from pinsa.dough import DoughParams
from pinsa.dough.model import PhysicalModel
from pinsa.errors import InputError
from pinsa.learning.collect import CollectJob, run_collect
from pinsa.learning.dataset import load_dataset
from pinsa.learning.fit import (
    PARAMETER_BOXES,
    ScanPair,
    first_presses,
    fit_physical,
    k_step_curve,
    k_step_error,
    pairs_error,
    press_maps,
    refit_online,
    split_doughs,
    with_values,
)
from pinsa.learning.model_file import (
    load_physical_model,
    parse_physical_model,
    physical_model_toml,
)


@pytest.fixture(scope="module")
def stiff_data(tmp_path_factory):
    """A model-backend dataset of a world whose spring-back (0.4) is far from the model's."""
    folder = tmp_path_factory.mktemp("fit")
    station = folder / "station.toml"
    station.write_text("[world]\nspring_back_range = [0.4, 0.4]\n")
    out = folder / "stiff.h5"
    run_collect(CollectJob(out_path=out, presses=60, seed=3, backend="model", station_path=station))
    return out


@pytest.fixture(scope="module")
def stiff_maps(stiff_data):
    return press_maps(load_dataset(stiff_data), DoughParams())


def test_maps_keep_every_press_and_chain_consecutive_scans(stiff_maps):
    assert sum(d.n_presses for d in stiff_maps) == 60
    d = stiff_maps[0]
    assert d.maps_m.shape[1:] == DoughParams().grid_shape()
    assert d.chain_starts(1) == list(range(d.n_presses))
    # one press per scan: every press is followed by the next
    assert d.chain_starts(3) == list(range(d.n_presses - 2))
    assert first_presses(stiff_maps, 7)[0].n_presses == min(7, d.n_presses)


def test_split_is_by_dough_and_seeded(stiff_maps):
    a_train, a_held = split_doughs(stiff_maps, 0.25, 0)
    _, b_held = split_doughs(stiff_maps, 0.25, 0)
    assert [d.dough_id for d in a_held] == [d.dough_id for d in b_held]
    ids = {d.dough_id for d in a_train} | {d.dough_id for d in a_held}
    assert len(ids) == len(stiff_maps) and not {d.dough_id for d in a_train} & {
        d.dough_id for d in a_held
    }
    with pytest.raises(InputError, match="at least 2"):
        split_doughs(stiff_maps[:1])


def test_errors_grow_with_the_presses_ahead_and_fall_with_the_right_values(stiff_maps):
    default = PhysicalModel()
    right = with_values(default, {"dough.spring_back": 0.4}, "right")
    curve = k_step_curve(default, stiff_maps, 3)
    assert all(e is not None for e in curve)
    assert curve[0].mae_m < curve[2].mae_m  # type: ignore[union-attr]
    assert k_step_error(right, stiff_maps, 3).mae_m < 0.8 * curve[2].mae_m  # type: ignore[union-attr]
    with pytest.raises(InputError, match="no chain of 99"):
        k_step_error(default, stiff_maps, 99)


def test_the_fit_moves_spring_back_towards_the_world_and_lowers_held_out_error(stiff_maps):
    train, held = split_doughs(stiff_maps, 0.25, 0)
    spring_back = (PARAMETER_BOXES["dough.spring_back"],)
    fit = fit_physical(train, max_evaluations=25, parameters=spring_back)
    assert fit.objective_m < fit.start_objective_m
    assert abs(fit.values["dough.spring_back"] - 0.4) < abs(0.15 - 0.4)
    assert k_step_error(fit.model, held, 1).mae_m < k_step_error(PhysicalModel(), held, 1).mae_m


def test_the_online_refit_adapts_to_one_doughs_pairs(stiff_maps):
    d = stiff_maps[0]
    pairs = [
        ScanPair(
            d.maps_m[d.before[s]].astype(float),
            (((float(d.press_xy_m[s, 0]), float(d.press_xy_m[s, 1])), float(d.yaw_rad[s])),),
            d.maps_m[d.after[s]].astype(float),
        )
        for s in range(4)
    ]
    start = PhysicalModel()
    refit = refit_online(start, pairs, max_evaluations=12)
    assert pairs_error(refit, pairs) < pairs_error(start, pairs)
    assert refit_online(start, []) is start


def test_a_model_file_round_trips_and_refuses_an_edit(tmp_path):
    model = with_values(PhysicalModel(), {"dough.spring_back": 0.33, "hand.tilt_deg": 20.0}, "x")
    f = tmp_path / "m.toml"
    f.write_text(physical_model_toml(model, {"dataset": "d.h5"}))
    back = load_physical_model(f)
    assert back.dough == model.dough and back.hand == model.hand
    f.write_text(f.read_text().replace("spring_back = 0.33", "spring_back = 0.34"))
    with pytest.raises(ConfigError, match="checksum"):
        load_physical_model(f)
    with pytest.raises(ConfigError, match="not a physical dough model"):
        parse_physical_model("[dough]\nspring_back = 0.2\n", "y.toml")
    with pytest.raises(ConfigError, match="not found"):
        load_physical_model(tmp_path / "none.toml")


def test_pinsa_fit_writes_the_model_and_its_report(stiff_data, tmp_path, capsys):
    out = tmp_path / "dough_model.toml"
    code = main(
        [
            "fit", str(stiff_data), "--out", str(out), "--max-evaluations", "8",
            "--split-seed", "1", "--quiet",
        ]
    )  # fmt: skip
    assert code == 0
    report = json.loads((tmp_path / "dough_model.toml.json").read_text())
    assert report["n_train_presses"] + report["n_heldout_presses"] == 60
    assert set(report["heldout_after_map_mae_m"]) == {"default", "fitted"}
    assert len(report["k_step_mae_m"]["fitted"]) == 5
    assert report["dataset_world"]["spring_back_range"] == [0.4, 0.4]
    model = load_physical_model(out)
    assert model.dough.spring_back == pytest.approx(report["fitted_values"]["dough.spring_back"])
    assert "held-out after-map MAE" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--out", "x.pt"], "a physical model is a .toml file"),
        (["--out", "x.toml", "--base", "b.toml"], "--kind learned"),
    ],
)
def test_pinsa_fit_refuses_bad_flags_in_one_line(stiff_data, tmp_path, capsys, args, words):
    args = [a if not a.endswith((".pt", ".toml")) else str(tmp_path / a) for a in args]
    assert main(["fit", str(stiff_data), *args]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_a_fitted_model_drives_the_twin_planner(stiff_data, tmp_path):
    out = tmp_path / "m.toml"
    args = ["fit", str(stiff_data), "--out", str(out), "--max-evaluations", "4", "--quiet"]
    assert main(args) == 0
    from pinsa.config import load_station, with_options
    from pinsa.run import strategy_context
    from pinsa.strategies.base import make_strategy

    cfg = with_options(load_station(None), None, out)
    strategy = make_strategy("twin-search", strategy_context(cfg))
    assert strategy.model.dough == load_physical_model(out).dough  # type: ignore[attr-defined]
    bad = with_options(load_station(None), None, tmp_path / "none.toml")
    with pytest.raises(ConfigError, match="not found"):
        strategy_context(bad)
    assert np.isfinite(strategy.model.dough.spring_back)  # type: ignore[attr-defined]


def test_every_fits_boxes_come_from_the_one_table():
    from pinsa.bench.paper_fit import FREE_PARAMETERS, PAPER_BOXES
    from pinsa.learning.fit import FIT_PARAMETERS, ONLINE_PARAMETERS

    for p in (*FIT_PARAMETERS, *ONLINE_PARAMETERS):
        assert PARAMETER_BOXES[p.key] == p
    for p in FREE_PARAMETERS:
        box = PAPER_BOXES.get(p.key, (PARAMETER_BOXES[p.key].low, PARAMETER_BOXES[p.key].high))
        assert (p.low, p.high) == box
    assert set(PAPER_BOXES) <= {p.key for p in FREE_PARAMETERS}
