"""``pinsa run`` end to end on the simulated station: determinism, files, CLI errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from pinsa.cli import main
from pinsa.config import StationConfig, TaskConfig
from pinsa.run import RunJob, run_flattening, simulate_episode

SHORT = StationConfig(task=TaskConfig(max_presses=4))


def _trace(ep):
    return [
        (
            s.height_m,
            s.time_s,
            s.state.centroid_xy_m,
            [(p.xy_m, p.yaw_rad, p.duration_s) for p in s.presses],
        )
        for s in ep.scans
    ]


@pytest.mark.slow
def test_same_seed_same_episode_bit_for_bit():
    a = simulate_episode(SHORT, "greedy", 5)
    b = simulate_episode(SHORT, "greedy", 5)
    assert _trace(a.episode) == _trace(b.episode)
    assert a.episode.duration_s == b.episode.duration_s
    assert a.volume_end_m3 == b.volume_end_m3
    c = simulate_episode(SHORT, "greedy", 6)
    assert _trace(c.episode) != _trace(a.episode)


@pytest.mark.slow
def test_run_writes_a_versioned_log_and_a_picture(tmp_path):
    result = run_flattening(RunJob(seed=1, out_dir=tmp_path, max_presses=3))
    doc = json.loads((tmp_path / "episode.json").read_text())
    assert doc["format_version"] == 1
    assert doc["outcome"] == result.episode.outcome == "max_presses"
    assert doc["presses"] == 3 == sum(len(s["presses"]) for s in doc["per_scan"])
    assert doc["scans"] == len(doc["per_scan"]) == 4
    assert doc["duration_s"] == pytest.approx(doc["press_time_s"] + doc["scan_time_s"])
    heights = [s["height_m"] for s in doc["per_scan"]]
    assert heights[-1] < heights[0]  # pressing lowered the dough as the camera saw it
    assert (tmp_path / "episode.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert result.volume_rel_error < 1e-9
    summary = result.summary()
    for word in ("outcome", "presses N_a", "scans", "time T", "N_a/s", "volume check"):
        assert word in summary


@pytest.mark.slow
def test_greedy_measures_what_the_simulator_knows():
    sim = simulate_episode(StationConfig(task=TaskConfig(max_presses=2)), "greedy", 2)
    ep = sim.episode
    # the camera's H tracks the true dough within a few mm (noise, pixel sampling)
    assert abs(ep.final_height_m - sim.true_final_height_m) < 0.004
    assert np.isfinite(ep.scans[0].state.centroid_xy_m).all()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--strategy", "gredy"], "unknown strategy 'gredy'; known: greedy"),
        (["run", "--timing", "fast"], "invalid choice: 'fast'"),
        (["run", "--max-presses", "0"], "expected a positive integer"),
        (["run", "--station", "/nonexistent.toml"], "station file not found"),
        (["run", "--strategy", "nn-greedy"], "nn-greedy needs a predictor"),
        (["bench", "--strategies", "greedy,foo"], "unknown ['foo']"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
def test_user_mistakes_are_one_line_errors(argv, needle, capsys, tmp_path):
    code = main([*argv, "--out", str(tmp_path / "o")] if argv[0] in ("run", "bench") else argv)
    err = capsys.readouterr().err
    assert code != 0
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_file_where_the_output_folder_should_be(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert main(["run", "--out", str(tmp_path / "f")]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


def test_console_script_exit_code():
    proc = subprocess.run(
        [sys.executable, "-m", "pinsa.cli", "run", "--strategy", "nope"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
