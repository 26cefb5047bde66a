"""The default ``pinsa bench`` as a new user runs it: 4 strategies x 20 seeds, predictor included.

Run: ``python benchmarks/bench_default.py`` (or ``make bench``). Nothing is reused: the predictor
for nn-greedy is collected (1000 station presses, collection seed 1000) and trained in the run.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
import common  # noqa: F401

# isort: split
import tempfile
import time


def run() -> str:
    from pinsa.bench.table1 import PREDICTOR_PRESSES, BenchJob, run_bench

    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = run_bench(BenchJob(out_dir=out))
        wall = time.perf_counter() - t0
    episodes_s = sum(r.wall_s for r in result.rows)
    return (
        "## The default `pinsa bench` from scratch (`bench_default`)\n\n"
        f"`pinsa bench` with its defaults (the paper's 4 strategies x {result.job.seeds} seeds, "
        f"timing `paper`, every core) in an empty folder: **{wall:.0f} s wall** ({wall / 60:.1f} "
        f"min) in all: collecting {PREDICTOR_PRESSES} station presses and training nn-greedy's "
        f"predictor, then the 80 episodes ({episodes_s:.0f} s of worker time).\n\n"
        + "\n".join(
            f"- {line}" if line[:1].isalpha() else line
            for line in result.summary().split("\n", 1)[1].rsplit("\n", 2)[0].splitlines()
        )
        + "\n"
    )


if __name__ == "__main__":
    print(run())
