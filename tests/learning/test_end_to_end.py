"""collect -> analyze -> train, end to end, as the CLI runs them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pinsa.cli import main
from pinsa.learning.analysis import AnalyzeJob, run_analyze
from pinsa.learning.collect import CollectJob, run_collect
from pinsa.learning.dataset import load_dataset
from pinsa.learning.train import TrainJob, run_train


@pytest.mark.slow
def test_model_backend_collect_analyze_train(tmp_path):
    data = tmp_path / "d.h5"
    run_collect(CollectJob(out_path=data, presses=100, seed=21, backend="model"))
    res = run_analyze(AnalyzeJob(data, tmp_path / "an", workers=1))
    doc = json.loads((tmp_path / "an" / "press_effect.json").read_text())
    assert doc["n_samples"] == res.n_samples == 100
    assert (tmp_path / "an" / "press_effect.png").stat().st_size > 10_000
    # the paper's Fig. 3 trend: both grow with the initial height at the press point
    assert doc["r_area"] > 0.2 and doc["r_depth"] > 0.2
    # the fast binning path agrees with the Delaunay path
    assert abs(doc["fast_vs_delaunay"]["r_area_diff"]) < 0.1
    assert abs(doc["fast_vs_delaunay"]["r_depth_diff"]) < 0.1
    tr = run_train(TrainJob(data, tmp_path / "model.pt", epochs=30, seed=0))
    report = tr.report
    assert report["sizes"]["n_samples"] == 100
    assert np.isfinite(report["test_error_m"])
    # the kept model is at least as good as its prior on the validation doughs, and on these
    # doughs the prior already beats the plain "highest point before the press"
    assert report["test_error_m"] < report["baselines"]["highest_before_m"]


@pytest.mark.slow
def test_station_collection_through_the_cli(tmp_path, capsys):
    """The real path: the MuJoCo station, its depth camera, the marker calibration."""
    data = tmp_path / "s.h5"
    assert main(["collect", "--out", str(data), "--presses", "6", "--seed", "2", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "6 presses" in out and "station backend" in out
    ds = load_dataset(data)
    assert ds.n_samples == 6
    # clouds as the camera saw them: segmented with the calibration from the markers
    T = ds.T_board_camera[0]
    assert not np.allclose(T, np.eye(4)) and np.allclose(T[3], [0, 0, 0, 1])
    n_points = np.diff(ds.cloud_offsets)
    assert n_points.min() > 500
    z = ds.cloud_points(0)[:, 2]
    assert 0.02 < z.max() < 0.08 and z.min() > 0.0
    assert main(["analyze", str(data), "--out", str(tmp_path / "an")]) == 0
    assert json.loads((tmp_path / "an" / "press_effect.json").read_text())["n_samples"] == 6
    # too little data for a split by dough: one line, no traceback
    assert main(["train", str(data), "--out", str(tmp_path / "m.pt"), "--epochs", "2"]) == 2
    err = capsys.readouterr().err
    assert "training needs at least 10" in err and "Traceback" not in err
