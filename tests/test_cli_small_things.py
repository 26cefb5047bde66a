"""The CLI's small promises (issue 16, items 1, 5 and 7): refusals before work, one error prefix,
``--version``, help that lists the strategies, and a stdout that cannot be written."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path
from types import SimpleNamespace

import pytest

from pinsa.cli import MAX_BENCH_SEEDS, main
from pinsa.errors import InputError
from pinsa.strategies import (
    StrategyContext,
    known_strategies,
    make_strategy,
    strategies_taking_model,
)

WORKSPACE = (-0.2, 0.2, -0.2, 0.2)


class _Job:
    """A stand-in for a job function: records the jobs it is given, runs nothing."""

    def __init__(self) -> None:
        self.jobs: list = []

    def __call__(self, job):
        self.jobs.append(job)
        episode = SimpleNamespace(outcome="flat", reason="")
        return SimpleNamespace(episode=episode, out_dir=None, summary=lambda: "stub summary")


@pytest.fixture
def run_job(monkeypatch):
    stub = _Job()
    monkeypatch.setattr("pinsa.run.run_flattening", stub)
    return stub


@pytest.fixture
def bench_job(monkeypatch):
    stub = _Job()
    monkeypatch.setattr("pinsa.bench.table1.run_bench", stub)
    return stub


def _one_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pinsa: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


# ---- --model only where a strategy reads it --------------------------------------------------


def test_the_strategies_said_to_take_a_model_are_the_ones_that_need_it():
    takers = strategies_taking_model()
    assert takers == ["nn-greedy"]
    for name in known_strategies():
        context = StrategyContext(workspace_m=WORKSPACE)
        if name in takers:
            with pytest.raises(InputError, match="needs a predictor"):
                make_strategy(name, context)
        else:
            make_strategy(name, context)  # builds without one: it never reads model_path


@pytest.mark.parametrize("strategy", ["greedy", "twin-search"])
def test_run_refuses_a_model_for_a_strategy_that_takes_none(strategy, run_job, capsys, tmp_path):
    argv = ["run", "--strategy", strategy, "--model", "m.pt", "--out", str(tmp_path)]
    assert main(argv) == 2
    _one_error(capsys, f"--model m.pt: {strategy} takes no model", "nn-greedy")
    assert run_job.jobs == []


def test_run_passes_a_model_to_the_strategy_that_takes_one(run_job, capsys, tmp_path):
    argv = ["run", "--strategy", "nn-greedy", "--model", "m.pt", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert [j.model_path for j in run_job.jobs] == ["m.pt"]


def test_bench_refuses_a_model_only_when_no_strategy_takes_one(bench_job, capsys, tmp_path):
    out = ["--out", str(tmp_path), "--quiet"]
    assert main(["bench", "--strategies", "greedy,twin-search", "--model", "m.pt", *out]) == 2
    _one_error(capsys, "greedy, twin-search take no model", "nn-greedy")
    assert bench_job.jobs == []
    assert main(["bench", "--strategies", "greedy,nn-greedy", "--model", "m.pt", *out]) == 0
    assert [j.model_path for j in bench_job.jobs] == ["m.pt"]


# ---- bench: a strategy named twice, --seeds, --workers -----------------------------------


def test_bench_refuses_a_strategy_named_twice(bench_job, capsys, tmp_path):
    argv = ["bench", "--strategies", "greedy,twin-search,greedy", "--out", str(tmp_path)]
    assert main(argv) == 2
    _one_error(capsys, "--strategies: greedy named more than once")
    assert bench_job.jobs == []


def test_bench_caps_the_seeds_with_the_reason(bench_job, capsys, tmp_path):
    out = ["--out", str(tmp_path), "--quiet"]
    assert main(["bench", "--seeds", "1000000000", *out]) == 2
    _one_error(capsys, "argument --seeds: at most 10000 doughs, got 1000000000", "days")
    assert bench_job.jobs == []
    assert main(["bench", "--seeds", str(MAX_BENCH_SEEDS), *out]) == 0
    assert bench_job.jobs[0].seeds == MAX_BENCH_SEEDS


def test_bench_uses_no_more_workers_than_cores_and_says_so(
    bench_job, capsys, tmp_path, monkeypatch
):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    out = ["--out", str(tmp_path), "--quiet"]
    assert main(["bench", "--workers", "8", *out]) == 0
    err = capsys.readouterr().err
    assert "--workers 8 is more than the 2 cores here: using 2" in err
    assert main(["bench", "--workers", "2", *out]) == 0
    assert capsys.readouterr().err == ""
    assert [j.workers for j in bench_job.jobs] == [2, 2]


# ---- messages, --version, --help -------------------------------------------------------------


def test_a_usage_mistake_has_one_prefix_once(capsys):
    assert main(["segment", "c.npy", "--extrinsics", "e.json", "--roi=1,2"]) == 2
    err = _one_error(capsys, "argument --roi: expected 6 values, got 2")
    assert err.count("--roi") == 1 and err.count("error") == 1
    assert err == (
        "pinsa: error: argument --roi: expected 6 values, got 2 (see 'pinsa segment --help')\n"
    )
    assert main([]) == 2
    err = _one_error(capsys, "required: verb (see 'pinsa --help')")
    assert err.count("pinsa") == 2  # the prefix and the hint, no "pinsa: error: pinsa: ..."


def test_version_is_the_installed_one(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"pinsa {version('pinsa')}\n"


@pytest.mark.parametrize("verb", ["run", "bench"])
def test_help_lists_every_registered_strategy(verb, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "500")  # no wrapping inside a hyphenated name
    with pytest.raises(SystemExit):
        main([verb, "--help"])
    out = capsys.readouterr().out
    assert ", ".join(known_strategies()) in out
    assert "nn-greedy needs --model" in out or verb == "bench"


# ---- station --out a folder; stdout that cannot be written -------------------------------


def test_station_out_a_folder_is_one_line_and_writes_nothing(tmp_path, capsys):
    assert main(["station", "--out", str(tmp_path)]) == 2
    _one_error(capsys, f"--out {tmp_path}: is a folder", "station.toml")
    assert list(tmp_path.iterdir()) == []
    assert list(tmp_path.parent.glob(f".{tmp_path.name}.*")) == []  # no temporary file left


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("argv", [["station"], ["--version"], ["--help"]])
@pytest.mark.parametrize("buffered", [True, False], ids=["buffered", "unbuffered"])
def test_a_full_stdout_is_one_error_line_and_a_failure(argv, buffered):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if not buffered:
        env["PYTHONUNBUFFERED"] = "1"
    # buffered (a user's shell): the write lands in the buffer and fails only at the flush
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-m", "pinsa.cli", *argv],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            timeout=60,
        )
    assert done.returncode == 1
    assert done.stderr == "pinsa: error: cannot write to stdout (No space left on device)\n"


# a verb whose own print() (not the CLI's checked writes) stays in stdout's buffer
_PRINTS = """
import sys
import pinsa.cli
import pinsa.perception.job
from pinsa.errors import InputError

def job(_):
    print("half a report")
    raise InputError("the job's own error")

pinsa.perception.job.run_segment = job
pinsa.cli._cmd_station = lambda args: print("a verb's own line") or 0
sys.exit(pinsa.cli.main(sys.argv[1:]))
"""


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize(
    ("argv", "rc", "stderr"),
    [
        (["station"], 1, "pinsa: error: cannot write to stdout (No space left on device)\n"),
        # the error is the job's, not the interpreter's "Exception ignored ..." and exit 120
        (["segment", "c.npy", "--extrinsics", "e.json"], 2, "pinsa: error: the job's own error\n"),
    ],
    ids=["flushed-before-exit", "error-not-hidden"],
)
def test_a_write_left_in_the_buffer_is_flushed_or_silenced_before_the_exit(argv, rc, stderr):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-c", _PRINTS, *argv],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            timeout=60,
        )
    assert (done.returncode, done.stderr) == (rc, stderr)


def test_collect_passes_force_to_the_job(monkeypatch, tmp_path):
    stub = _Job()
    monkeypatch.setattr("pinsa.learning.collect.run_collect", stub)
    out = str(tmp_path / "d.h5")
    assert main(["collect", "--out", out, "--presses", "3", "--force", "--quiet"]) == 0
    assert main(["collect", "--out", out, "--presses", "3", "--quiet"]) == 0
    assert [j.force for j in stub.jobs] == [True, False]
