"""Ctrl-C in ``pinsa bench``, sent as a terminal sends it: SIGINT to the whole process group.

One Ctrl-C stops dispatching, saves what is done and says how to resume, within a few seconds;
two exit at once and leave no worker behind. Each runs a real bench (greedy x 6 seeds, 2 spawned
workers, 3 presses an episode) in a session of its own (``tests/reliability/interrupts.py``).
"""

from __future__ import annotations

import re
import shlex

import pytest

from reliability.interrupts import (
    ONE_LIMIT_S,
    TWO_LIMIT_S,
    bench_trial,
    journal_rows,
    reference,
    resume,
    short_station,
)

SEEDS = 6  # episodes on 2 workers: more than run at once, and than the old pool had in flight


@pytest.mark.usefixtures("need_gl")
def test_one_ctrl_c_saves_the_finished_episodes_says_how_to_resume_and_resumes(tmp_path):
    # 6 episodes on 2 workers: some are still queued when Ctrl-C comes, so some are left
    trial, out = bench_trial(tmp_path, "b", signals=1, limit_s=60.0, seeds=SEEDS)
    ref = reference(tmp_path, SEEDS)  # meanwhile, the same bench uninterrupted
    try:
        assert trial.returncode == 130, trial.stderr
        assert trial.exit_s <= ONE_LIMIT_S, f"took {trial.exit_s:.1f} s to stop"
        assert trial.left == [], "processes left behind"
        # the resume hint names this bench's own command line
        hint = re.search(
            r"(\d+) of 6 episodes saved in (\S+).*?; continue with: (.+)", trial.stderr
        )
        assert hint is not None, trial.stderr
        assert "pinsa bench --strategies greedy --seeds 6 --workers 2" in hint[3]
        assert hint[3].endswith("--resume") and str(out) in hint[3]
        assert int(hint[1]) == trial.saved >= 1
        kept = journal_rows(out)
        assert len(kept) == trial.saved < SEEDS  # something was left to resume
        resumed = resume(out, short_station(tmp_path), SEEDS)
    finally:
        ref.wait(timeout=120)
    expected = journal_rows(tmp_path / "reference")
    assert len(expected) == SEEDS
    assert resumed == expected
    assert (out / "results.json").exists()


@pytest.mark.usefixtures("need_gl")
def test_a_second_ctrl_c_exits_at_once_and_leaves_no_process(tmp_path):
    # some episodes are still queued when the first Ctrl-C comes (what hung before)
    trial, _ = bench_trial(tmp_path, "b", signals=2, limit_s=20.0, seeds=SEEDS)
    assert trial.returncode == 130, trial.stderr
    assert trial.exit_s <= TWO_LIMIT_S, f"took {trial.exit_s:.1f} s after the second Ctrl-C"
    assert trial.left == [], "processes left behind"
    assert trial.saved >= 1


def test_the_resume_hint_is_a_command_line_that_rebuilds_the_same_job(tmp_path):
    from pinsa.bench.table1 import BenchJob, resume_command
    from pinsa.cli import build_parser
    from pinsa.config import FaultConfig, parse_faults

    station = tmp_path / "my station.toml"  # a space: the hint quotes it
    job = BenchJob(
        strategies=("greedy", "human-like"),
        seeds=4,
        timing="measured",
        workers=3,
        out_dir=tmp_path / "out",
        station_path=station,
        model_path="m.pt",
        faults=parse_faults("camera_timeout=0.1,press_stop=0.05"),
    )
    line = resume_command(job, FaultConfig())
    argv = shlex.split(line)
    assert argv[:2] == ["pinsa", "bench"] and argv[-1] == "--resume"
    args = build_parser().parse_args(argv[1:])
    assert args.strategies == "greedy,human-like" and args.seeds == 4 and args.workers == 3
    assert args.timing == "measured" and args.quiet and args.resume
    assert args.out == str(job.out_dir) and args.station == str(station) and args.model == "m.pt"
    assert parse_faults(args.faults) == job.faults
