import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from perception_scenes import GRID_X, GRID_Y, scene

from pinsa.cli import main
from pinsa.config import PerceptionConfig
from pinsa.errors import InputError, PerceptionError
from pinsa.perception.io import read_extrinsics, write_extrinsics, write_ply
from pinsa.perception.job import SegmentJob, run_segment
from pinsa.testing.clouds import default_view, render_cloud


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("segment")
    s = scene()
    write_ply(d / "cloud.ply", s.cloud)
    np.save(d / "cloud.npy", s.cloud)
    write_extrinsics(d / "T.json", s.T_true)
    T, K = default_view()
    board = render_cloud(
        np.zeros((GRID_Y.size, GRID_X.size)), GRID_X, GRID_Y, T, K, np.random.default_rng(0)
    )
    write_ply(d / "board.ply", board)
    (d / "corrupt.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 9\n")
    (d / "nan.json").write_text(
        '{"T_board_camera": [[NaN, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}'
    )
    (d / "bad.json").write_text("{")
    return d, s


def test_run_segment_reports_plain_numbers(files):
    d, s = files
    report = run_segment(SegmentJob(d / "cloud.ply", d / "T.json"))
    assert set(report) == {
        "height_m",
        "height_se_m",
        "centroid_m",
        "axis",
        "highest_m",
        "n_points",
        "clipped_by_roi",
    }
    assert report["clipped_by_roi"] == []  # the dough lies well inside the default ROI
    assert type(report["height_m"]) is float and type(report["n_points"]) is int
    # H's standard error: the depth noise near the top (1.5 mm at 1 m), not zero, not cm
    assert type(report["height_se_m"]) is float and 2e-4 < report["height_se_m"] < 3e-3
    assert all(type(v) is float for v in report["centroid_m"] + report["axis"])
    assert abs(report["height_m"] - s.peak_m) < 2.5e-3
    truth_c, _ = s.truth_footprint()
    assert np.hypot(*np.subtract(report["centroid_m"], truth_c)) < 4e-3
    assert json.loads(json.dumps(report)) == report
    # .npy and .ply hold the same cloud.
    assert run_segment(SegmentJob(d / "cloud.npy", d / "T.json")) == report


def test_roi_is_validated_and_used(files):
    d, _ = files
    tight = run_segment(
        SegmentJob(d / "cloud.ply", d / "T.json", (-0.02, 0.2, -0.2, 0.2, -0.03, 0.15))
    )
    full = run_segment(SegmentJob(d / "cloud.ply", d / "T.json"))
    assert tight["n_points"] < full["n_points"]
    with pytest.raises(InputError, match="--roi"):
        run_segment(SegmentJob(d / "cloud.ply", d / "T.json", (0.2, -0.2, -0.2, 0.2, -0.03, 0.15)))
    with pytest.raises(InputError, match="6 values"):
        run_segment(SegmentJob(d / "cloud.ply", d / "T.json", (0.0, 1.0)))
    with pytest.raises(PerceptionError, match="in the ROI"):
        run_segment(SegmentJob(d / "cloud.ply", d / "T.json", (1.0, 1.1, 1.0, 1.1, 0.0, 0.1)))


def test_cli_prints_the_report_as_json(files, capsys):
    d, _ = files
    assert main(["segment", str(d / "cloud.ply"), "--extrinsics", str(d / "T.json")]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert json.loads(out) == run_segment(SegmentJob(d / "cloud.ply", d / "T.json"))


@pytest.mark.parametrize(
    ("args", "code", "match"),
    [
        (["missing.ply", "--extrinsics", "T.json"], 2, "cloud not found"),
        (["corrupt.ply", "--extrinsics", "T.json"], 2, "end_header"),
        (["cloud.ply", "--extrinsics", "bad.json"], 2, "not valid JSON"),
        (["cloud.ply", "--extrinsics", "nan.json"], 2, "NaN"),
        (["cloud.ply", "--extrinsics", "none.json"], 2, "not found"),
        (["cloud.ply"], 2, "--extrinsics"),
        (["cloud.ply", "--extrinsics", "T.json", "--roi=1,2,3"], 2, "--roi"),
        (["cloud.ply", "--extrinsics", "T.json", "--roi=1,1.1,1,1.1,0,0.1"], 3, "ROI"),
        (["board.ply", "--extrinsics", "T.json"], 3, "no dough"),
    ],
)
def test_cli_errors_are_one_line(files, capsys, monkeypatch, args, code, match):
    d, _ = files
    monkeypatch.chdir(d)
    assert main(["segment", *args]) == code
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("pinsa: error:")
    assert match in err and "Traceback" not in err


def test_cli_as_a_subprocess(files):
    d, _ = files
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "pinsa.cli", "segment"]
    ok = subprocess.run(
        [*cmd, "cloud.ply", "--extrinsics", "T.json"],
        cwd=d,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["n_points"] > 1000
    bad = subprocess.run(
        [*cmd, "corrupt.ply", "--extrinsics", "T.json"],
        cwd=d,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr


def _segment(d, capsys, *args):
    rc = main(["segment", str(d / "cloud.ply"), "--extrinsics", str(d / "T.json"), *args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_a_roi_top_below_the_dough_is_flagged_and_warned(files, capsys):
    # issue 16: the top at 1 cm cut a 50 mm dough to H = 9.9 mm, reported with exit 0 and no word
    d, s = files
    rc, out, err = _segment(d, capsys, "--roi=-0.2,0.2,-0.2,0.2,-0.03,0.01")
    report = json.loads(out)
    assert rc == 0 and report["height_m"] < 0.5 * s.peak_m  # the crop did cut it ...
    assert report["clipped_by_roi"] == ["top"]  # ... and the report says so
    assert err.count("\n") == 1 and err.startswith("pinsa: warning:")
    assert "top (+0.010 m)" in err and "height" in err and "--roi" in err


def test_a_roi_side_through_the_dough_is_flagged_like_the_loops_roi_edge(files, capsys):
    from pinsa.perception.measure import measure
    from pinsa.perception.pipeline import roi_edge
    from pinsa.perception.segment import segment_dough

    d, s = files
    roi = (-0.2, 0.03, -0.2, 0.2, -0.03, 0.15)  # x_max cuts the dough (centre x = 0.02)
    rc, out, err = _segment(d, capsys, "--roi=" + ",".join(map(str, roi)))
    assert rc == 0 and json.loads(out)["clipped_by_roi"] == ["x_max"]
    assert "x_max (+0.030 m)" in err and "footprint" in err
    # the loop's side test is the same one
    cfg = dataclasses.replace(PerceptionConfig(), roi_m=roi)
    state = measure(segment_dough(s.cloud, s.T_true, cfg, np.random.default_rng(0)))
    assert "x = +0.030" in roi_edge(state, roi)
    quiet = run_segment(SegmentJob(d / "cloud.ply", d / "T.json", roi, quiet=True))
    assert quiet["clipped_by_roi"] == ["x_max"] and capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("roi", "match"),
    [
        ("-1e300,1e300,-1e300,1e300,-1e300,1e300", "more than 3 m from the board"),
        ("-0.2,0.2,-0.2,0.2,-0.03,-0.01", "not above the board surface"),
        ("-0.2,0.2,-0.2,0.2,0.01,0.15", "board plane"),
        ("-0.2,0.2,-0.2,0.2,-0.03,0.002", "above_plane_m"),
        ("-0.2,0.2,-0.2,0.2,-0.03,2.0", "takes in the arm"),
        ("-0.2,0.2,-0.2,0.2,-0.03,inf", "finite"),
    ],
)
def test_an_absurd_roi_is_refused_in_one_line(files, capsys, roi, match):
    d, _ = files
    rc, out, err = _segment(d, capsys, f"--roi={roi}")
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("pinsa: error:") and "--roi" in err
    assert match in err


def test_extrinsics_written_as_strings_or_booleans_are_refused(files, capsys):
    d, s = files
    as_text = [[str(v) for v in row] for row in s.T_true.tolist()]
    (d / "strings.json").write_text(json.dumps({"T_board_camera": as_text}))
    flags = np.eye(4, dtype=bool).tolist()
    (d / "bools.json").write_text(json.dumps({"T_board_camera": flags}))
    for name, what in (("strings.json", "str"), ("bools.json", "bool")):
        with pytest.raises(InputError, match=f"must be a number, got {what}"):
            read_extrinsics(d / name)
        rc = main(["segment", str(d / "cloud.ply"), "--extrinsics", str(d / name)])
        out, err = capsys.readouterr()
        assert rc == 2 and out == "" and name in err and err.count("\n") == 1
