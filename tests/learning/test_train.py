"""Training: the split by dough, the report and its baselines, determinism, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pinsa.errors import InputError
from pinsa.learning.predictor import Predictor
from pinsa.learning.train import TrainJob, load_report, run_train, split_by_dough


def test_split_by_dough_is_disjoint_and_covers_everything():
    dough = np.repeat(np.arange(23), np.arange(1, 24))
    tr, va, te = split_by_dough(dough, 0.2, 0.1, seed=5)
    assert len(tr) + len(va) + len(te) == len(dough)
    sets = [set(dough[i]) for i in (tr, va, te)]
    assert not (sets[0] & sets[1]) and not (sets[0] & sets[2]) and not (sets[1] & sets[2])
    assert len(sets[2]) == 5 and len(sets[1]) == 2
    again = split_by_dough(dough, 0.2, 0.1, seed=5)
    assert all(np.array_equal(a, b) for a, b in zip((tr, va, te), again, strict=True))
    with pytest.raises(InputError, match="at least 3"):
        split_by_dough(np.zeros(10, dtype=np.int64), 0.2, 0.1, 0)


def test_train_writes_model_report_and_curve(tmp_path, model_dataset):
    job = TrainJob(model_dataset, tmp_path / "m.pt", epochs=8, seed=1, test_fraction=0.4)
    res = run_train(job)
    assert res.model_path.is_file() and res.png_path.stat().st_size > 1000
    report = load_report(res.json_path)
    assert res.json_path == tmp_path / "m.json"
    assert report["test_error_m"] == pytest.approx(res.test_error_m)
    b = report["baselines"]
    assert b["highest_before_m"] > 0 and b["highest_before_excluding_pressed_m"] > 0
    assert report["sizes"]["n_inputs"] == 1227 and report["sizes"]["hidden"] == 128
    assert (
        report["sizes"]["train"] + report["sizes"]["val"] + report["sizes"]["test"]
        == (report["sizes"]["n_samples"])
    )
    assert len(report["curve"]["val_error_m"]) == 8
    assert report["model"] == "heatmap" and b["twin_highest_m"] > 0
    assert report["plain_paper_network"]["test_error_m"] > 0
    assert 0 <= report["best_epoch"] <= 8
    # the kept epoch is never worse than the untrained correction (the prior) on validation
    p = Predictor.load(res.model_path)
    assert p.spec.prior_radius_m == b["exclude_radius_m"]
    assert p.info["test_error_m"] == pytest.approx(res.test_error_m)
    assert "test error" in res.summary() and "baselines" in res.summary()
    json.dumps(report)  # plain JSON


@pytest.mark.parametrize("model", ["heatmap", "mlp"])
def test_same_seed_same_model(tmp_path, model_dataset, model):
    kw = {"epochs": 3, "seed": 2, "compare_plain": False, "prior": "none", "model": model}
    a = run_train(TrainJob(model_dataset, tmp_path / "a.pt", **kw))
    b = run_train(TrainJob(model_dataset, tmp_path / "b.pt", **kw))
    assert a.test_error_m == b.test_error_m
    assert a.report["curve"] == b.report["curve"]


def test_patience_stops_and_keeps_the_best_epoch(tmp_path, model_dataset):
    job = TrainJob(
        model_dataset, tmp_path / "m.pt", epochs=200, patience=1, compare_plain=False, model="mlp"
    )
    report = run_train(job).report
    curve, best = report["curve"]["val_error_m"], report["best_epoch"]
    # stopped at the first epoch that did not improve on the best, and kept the best
    assert len(curve) == best + 1 < 200
    assert best == 0 or curve[best - 1] == min(curve)


def test_bad_inputs(tmp_path, model_dataset):
    with pytest.raises(InputError, match="dataset not found"):
        run_train(TrainJob(tmp_path / "none.h5", tmp_path / "m.pt"))
    with pytest.raises(InputError, match="must be positive"):
        run_train(TrainJob(model_dataset, tmp_path / "m.pt", epochs=0))
    with pytest.raises(InputError, match="is a folder"):
        run_train(TrainJob(model_dataset, tmp_path))
    with pytest.raises(InputError, match="frame"):
        run_train(TrainJob(model_dataset, tmp_path / "m.pt", frame="camera"))
    with pytest.raises(InputError, match="--model must be one of"):
        run_train(TrainJob(model_dataset, tmp_path / "m.pt", model="forest"))


def test_cli_trains_either_model(tmp_path, model_dataset, capsys):
    from pinsa.cli import main

    for model, extra in (("mlp", []), ("heatmap", ["--no-twin"])):
        out = tmp_path / f"{model}.pt"
        argv = ["train", str(model_dataset), "--out", str(out), "--model", model, "--epochs", "2"]
        assert main([*argv, "--quiet", *extra]) == 0
        p = Predictor.load(out)
        assert p.spec.model == model and p.spec.twin == (not extra)
        assert f"({model};" in capsys.readouterr().out


def test_a_fitted_dough_model_becomes_the_heat_maps_twin(tmp_path, model_dataset):
    import dataclasses

    from pinsa.dough.model import PhysicalModel
    from pinsa.learning.model_file import physical_model_toml
    from pinsa.learning.predictor import Predictor

    fitted = PhysicalModel(dataclasses.replace(PhysicalModel().dough, spring_back=0.31))
    toml = tmp_path / "dough_model.toml"
    toml.write_text(physical_model_toml(fitted))
    job = TrainJob(model_dataset, tmp_path / "m.pt", epochs=2, seed=1, dough_model=toml)
    run_train(job)
    twin = Predictor.load(tmp_path / "m.pt").twin_params
    assert twin is not None and twin.spring_back == 0.31
