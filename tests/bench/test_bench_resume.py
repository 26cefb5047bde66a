"""Nothing finished is lost: the bench journal, ``--resume``, and a real SIGKILL mid-benchmark."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from pinsa.bench.table1 import (
    JOURNAL_NAME,
    BenchJob,
    BenchJournal,
    EpisodeRow,
    run_bench,
)
from pinsa.errors import InputError

SETTINGS = {"timing": "paper", "station_sha256": "abc", "model_sha256": None}


def row(strategy="greedy", seed=0, final=0.024):
    return EpisodeRow(strategy, seed, "flat", 3, 4, 20.0, 12.0, 8.0, 0.15, final, 0.023, 1.5)


def test_rows_survive_a_round_trip_bit_for_bit(tmp_path):
    path = tmp_path / JOURNAL_NAME
    journal, done = BenchJournal.open(path, SETTINGS, resume=False)
    assert done == {}
    rows = [row(seed=0, final=0.1 + 0.2), row("human-like", 1, final=float("nan"))]
    for r in rows:
        journal.append(r)
    _, done = BenchJournal.open(path, SETTINGS, resume=True)
    assert done[("greedy", 0)] == rows[0]
    assert np.isnan(done[("human-like", 1)].final_height_m)


def test_a_torn_or_corrupt_line_is_dropped_and_the_rest_kept(tmp_path):
    path = tmp_path / JOURNAL_NAME
    journal, _ = BenchJournal.open(path, SETTINGS, resume=False)
    for seed in range(4):
        journal.append(row(seed=seed))
    lines = path.read_bytes().split(b"\n")
    lines[2] = lines[2].replace(b'"presses": 3', b'"presses": 4')  # checksum no longer fits
    data = b"\n".join(lines)
    path.write_bytes(data[:-20])  # the last line cut short, as a kill mid-write leaves it
    _, done = BenchJournal.open(path, SETTINGS, resume=True)
    assert sorted(k[1] for k in done) == [0, 2]
    # the journal was rewritten without the bad lines, ready for appends
    assert path.read_bytes().count(b"\n") == 3 and path.read_bytes().endswith(b"\n")


def test_resume_refuses_another_job_or_another_file(tmp_path):
    path = tmp_path / JOURNAL_NAME
    BenchJournal.open(path, SETTINGS, resume=False)
    with pytest.raises(InputError, match=r"other settings \(timing differ"):
        BenchJournal.open(path, {**SETTINGS, "timing": "measured"}, resume=True)
    path.write_text("hello\n")
    with pytest.raises(InputError, match="not a pinsa bench journal"):
        BenchJournal.open(path, SETTINGS, resume=True)
    # without --resume a new journal starts
    _, done = BenchJournal.open(path, SETTINGS, resume=False)
    assert done == {} and json.loads(path.read_text())["kind"] == "pinsa bench journal"


STATION = "[task]\nmax_presses = 2\n"


def _job(folder, out, **kw):
    station = folder / "station.toml"
    if not station.exists():
        station.write_text(STATION)
    base = BenchJob(strategies=("greedy",), seeds=2, workers=1, out_dir=out, station_path=station)
    return dataclasses.replace(base, **kw)


def _rows(rows):
    return {(r.strategy, r.seed): dataclasses.replace(r, wall_s=0.0) for r in rows}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("bench")


@pytest.fixture(scope="module")
def reference(folder):
    """The rows of an uninterrupted run (2 short Greedy episodes)."""
    return _rows(run_bench(_job(folder, folder / "ref")).rows)


@pytest.mark.slow
def test_resume_runs_only_the_missing_episodes(folder, reference):
    first = run_bench(_job(folder, folder / "b", seeds=1))
    more = run_bench(_job(folder, folder / "b", resume=True))
    (kept,) = first.rows
    again = next(r for r in more.rows if r.seed == kept.seed)
    assert again.wall_s == kept.wall_s  # taken from the journal, not run again
    assert _rows(more.rows) == reference


@pytest.mark.slow
def test_a_benchmark_killed_with_sigkill_resumes_to_the_same_rows(folder, reference):
    out = folder / "killed"
    station = folder / "station.toml"
    cmd = [
        sys.executable,
        "-m",
        "pinsa.cli",
        "bench",
        "--strategies",
        "greedy",
        "--seeds",
        "2",
        "--workers",
        "1",
        "--station",
        str(station),
        "--out",
        str(out),
        "--quiet",
    ]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    journal = out / JOURNAL_NAME
    deadline = time.monotonic() + 120
    # kill once the first episode is in, part-way through the second
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_bytes().count(b"\n") >= 2:
            time.sleep(0.2)
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the benchmark finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = journal.read_bytes().count(b"\n") - 1
    assert done_before == 1
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, env=env)
    assert resumed.returncode == 0, resumed.stderr
    _, rows = BenchJournal.open(
        journal, json.loads(journal.read_text().splitlines()[0])["settings"], resume=True
    )
    assert {k: dataclasses.replace(r, wall_s=0.0) for k, r in rows.items()} == reference
    doc = json.loads((out / "results.json").read_text())
    assert doc["strategies"]["greedy"]["presses"]["values"] == [
        reference[("greedy", s)].presses for s in (0, 1)
    ]
