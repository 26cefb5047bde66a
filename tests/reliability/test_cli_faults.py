"""``--faults`` and ``--resume`` on the command line."""

from __future__ import annotations

import json
import tomllib

from pinsa.cli import main
from pinsa.config import FAULT_NAMES


def test_run_with_faults_logs_them_and_keeps_the_station_it_ran(tmp_path, need_gl, capsys):
    out = tmp_path / "run"
    rc = main(
        ["run", "--faults", "press_stop=1", "--max-presses", "2", "--out", str(out), "--quiet"]
    )
    assert rc == 12  # aborted
    doc = json.loads((out / "episode.json").read_text())
    kinds = [e["kind"] for e in doc["events"]]
    assert doc["outcome"] == "aborted" and "fault:press_stop" in kinds and "press_failed" in kinds
    station = tomllib.loads((out / "station.toml").read_text())
    assert station["faults"]["press_stop"] == 1.0
    assert "events" in capsys.readouterr().out


def test_a_bad_faults_spec_is_one_line_listing_the_faults(tmp_path, capsys):
    for verb in ("run", "bench"):
        rc = main([verb, "--faults", "camera_timout=0.1", "--out", str(tmp_path / verb)])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and err.startswith("pinsa: error: --faults")
        assert all(name in err for name in FAULT_NAMES)


def test_bench_resume_refuses_a_journal_of_another_job(tmp_path, capsys):
    (tmp_path / "episodes.jsonl").write_text("not a journal\n")
    rc = main(
        [
            "bench",
            "--strategies",
            "greedy",
            "--seeds",
            "1",
            "--resume",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    err = capsys.readouterr().err
    # told by its content before any work (pinsa.outputs): not a journal, so not continued
    assert rc == 2 and "not a benchmark journal" in err and err.count("\n") == 1
