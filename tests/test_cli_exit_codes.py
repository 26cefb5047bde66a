"""``pinsa run``'s exit status tells a script how the episode ended (issue 16, item 7)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from pinsa.cli import main
from pinsa.errors import BROKEN_PIPE_EXIT_CODE, INTERRUPTED_EXIT_CODE, PinsaError
from pinsa.loop import OUTCOME_EXIT_CODES, OUTCOMES

SUCCESSES = ("flat", "max_presses", "dry_run")
FAILURES = ("stalled", "perception_failed", "aborted")


def _error_codes() -> set[int]:
    classes = [PinsaError]
    for cls in classes:
        classes.extend(cls.__subclasses__())
    return {c.exit_code for c in classes} | {INTERRUPTED_EXIT_CODE, BROKEN_PIPE_EXIT_CODE}


def test_one_code_per_outcome_none_an_error_code():
    assert set(OUTCOME_EXIT_CODES) == set(OUTCOMES) == {*SUCCESSES, *FAILURES}
    assert all(OUTCOME_EXIT_CODES[o] == 0 for o in SUCCESSES)
    failed = [OUTCOME_EXIT_CODES[o] for o in FAILURES]
    assert 0 not in failed and len(set(failed)) == len(failed)
    assert {1, 2, 3, 4, 5, 130, 141} <= _error_codes()  # the errors this module knows
    assert not set(failed) & _error_codes()
    assert all(0 < c < 126 for c in failed)  # below the shell's 126+ (not run, signals)


@pytest.mark.parametrize("outcome", OUTCOMES)
def test_run_exits_with_its_outcome_code(outcome, monkeypatch, capsys, tmp_path):
    episode = SimpleNamespace(outcome=outcome, reason=f"why {outcome}")
    result = SimpleNamespace(
        episode=episode, out_dir=tmp_path, summary=lambda: f"  outcome        {outcome}"
    )
    monkeypatch.setattr("pinsa.run.run_flattening", lambda job: result)
    rc = main(["run", "--out", str(tmp_path), "--quiet"])
    out, err = capsys.readouterr()
    assert rc == OUTCOME_EXIT_CODES[outcome]
    assert f"outcome        {outcome}" in out  # the summary is printed whatever the outcome
    if outcome in SUCCESSES:
        assert rc == 0 and err == ""
    else:
        assert rc not in (0, *_error_codes())
        # one error line, as every failed command gives, naming the outcome, reason and log
        assert err.count("\n") == 1 and err.startswith("pinsa: error: the episode ended ")
        assert f"{outcome}: why {outcome} (exit {rc}" in err and "episode.json" in err


@pytest.mark.slow
@pytest.mark.parametrize(
    ("faults", "outcome"),
    [("camera_timeout=1", "perception_failed"), ("press_stop=1", "aborted")],
)
def test_a_failed_episode_writes_its_files_then_exits_non_zero(faults, outcome, tmp_path, need_gl):
    out = tmp_path / "run"
    argv = ["run", "--faults", faults, "--max-presses", "2", "--out", str(out), "--quiet"]
    done = subprocess.run(
        [sys.executable, "-m", "pinsa.cli", *argv], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == OUTCOME_EXIT_CODES[outcome] != 0, done.stderr
    doc = json.loads((out / "episode.json").read_text())
    assert doc["outcome"] == outcome
    assert Path(out / "episode.png").read_bytes()[:4] == b"\x89PNG"
    assert f"outcome        {outcome}" in done.stdout
    assert done.stderr.count("pinsa: error:") == 1 and "Traceback" not in done.stderr
