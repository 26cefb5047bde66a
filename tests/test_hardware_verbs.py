"""station --check, capture and calibrate on the simulated station, and their errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from pinsa.cli import main
from pinsa.config import StationConfig
from pinsa.hardware import CalibrateJob, calibrate_station
from pinsa.perception.io import read_cloud, read_extrinsics
from pinsa.perception.pipeline import CalibrationFile

pytestmark = pytest.mark.usefixtures("need_gl")


def test_check_reports_the_camera_and_the_robot(capsys):
    assert main(["station", "--check"]) == 0
    out = capsys.readouterr().out
    assert "camera (sim)" in out and "640x576" in out and "robot (sim)" in out


def test_capture_writes_the_cloud_segment_reads_and_calibrate_the_pose_it_needs(tmp_path, capsys):
    cloud, ir, cal = tmp_path / "c.npy", tmp_path / "ir.png", tmp_path / "cal.json"
    assert main(["capture", "--out", str(cloud), "--ir", str(ir)]) == 0
    assert main(["calibrate", "--out", str(cal)]) == 0
    points = read_cloud(cloud)
    assert points.shape == (576, 640, 3) and points.dtype == np.float32
    assert cv2.imread(str(ir), cv2.IMREAD_UNCHANGED).shape == (576, 640)
    T = read_extrinsics(cal)  # what `segment --extrinsics` reads ...
    kept, note = CalibrationFile(cal, StationConfig()).load()  # ... and [task] calibration_file
    assert kept is not None and np.allclose(kept.T_board_camera, T), note
    capsys.readouterr()
    assert main(["segment", str(cloud), "--extrinsics", str(cal)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert 0.035 < report["height_m"] < 0.06  # the default station's first dough, ~46 mm


def test_calibrate_matches_the_simulator_s_true_camera_pose(tmp_path):
    from pinsa.sim.station import build_sim_station

    result = calibrate_station(CalibrateJob(StationConfig(), tmp_path / "c.json"))
    truth = build_sim_station(StationConfig(), np.random.default_rng(0)).truth_T_board_camera
    assert np.abs(result.calibration.T_board_camera[:3, 3] - truth[:3, 3]).max() < 0.003


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["capture", "--out", "x.ply"], "expected a .npy file name"),
        (["capture", "--out", "c.npy", "--ir", "ir.jpg"], "expected a .png file name"),
        (["calibrate", "--out", "cal.toml"], "expected a .json file name"),
        (["record", "--out", "r.npz", "--frames", "5000"], "between 1 and 3000 frames"),
    ],
)
def test_bad_output_paths_fail_in_one_line_before_any_work(argv, message, tmp_path, capsys):
    argv = [
        a if not a.endswith(("npy", "ply", "png", "jpg", "toml", "npz")) else str(tmp_path / a)
        for a in argv
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_calibrate_without_markers_fails_cleanly_and_writes_nothing(tmp_path, capsys):
    station = tmp_path / "s.toml"
    station.write_text("[faults]\nmarker_hidden = 1.0\n[task]\ncapture_retries = 1\n")
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--station", str(station), "--out", str(out)]) == 3
    assert "both markers not found in 2 frames" in capsys.readouterr().err
    assert not out.exists()


def test_confirm_without_a_terminal_is_refused_before_anything_opens(tmp_path, capsys):
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "pinsa.cli", "run", "--confirm", "--out", str(tmp_path / "r")],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and "--confirm asks on the terminal" in done.stderr
    assert not (tmp_path / "r").exists()
