"""The paper's Table 1 over 20 seeds, the beyond-the-paper planners beside it, and the wall time.

Run: ``python benchmarks/bench_table1.py`` (or ``make bench``); the same as ``pinsa bench
--seeds 20`` with ``--strategies`` the paper's four plus twin-greedy, twin-search, mpc and the
oracle (a bound: it plans on the simulator's true dough).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import earlier_predictor, out_dir

# isort: split
import time

PAPER = ("greedy", "nn-greedy", "human-like", "greedy-random")
CLAIM_STARTS = ("Greedy", "NN-Greedy", "NN-Greedy's", "Greedy-random", "Human-like")
BEYOND = ("twin-greedy", "twin-search", "mpc", "oracle")


def _ratio_lines(rows: list) -> list[str]:
    import numpy as np

    def v(s: str, m: str) -> np.ndarray:
        return np.array([getattr(r, m) for r in rows if r.strategy == s], float)

    def paired(a: str, b: str, m: str) -> tuple[float, int, int]:
        va = {r.seed: getattr(r, m) for r in rows if r.strategy == a}
        vb = {r.seed: getattr(r, m) for r in rows if r.strategy == b}
        seeds = sorted(set(va) & set(vb))
        ratios = np.array([va[k] / vb[k] for k in seeds])
        return float(np.median(ratios)), int(sum(va[k] <= vb[k] for k in seeds)), len(seeds)

    out = []
    for a, b, m, what in (
        ("nn-greedy", "greedy", "duration_s", "T nn-greedy / T greedy (paper 0.77)"),
        ("nn-greedy", "greedy", "presses", "N_a nn-greedy / N_a greedy (paper 1.07)"),
        ("human-like", "greedy", "presses", "N_a human-like / N_a greedy (paper 1.33)"),
        ("greedy-random", "nn-greedy", "presses", "N_a greedy-random / N_a nn-greedy (paper 1.25)"),
        ("twin-greedy", "greedy", "presses", "N_a twin-greedy / N_a greedy"),
        ("twin-greedy", "greedy", "duration_s", "T twin-greedy / T greedy"),
        ("twin-search", "greedy", "presses", "N_a twin-search / N_a greedy"),
        ("twin-search", "greedy", "duration_s", "T twin-search / T greedy"),
        ("mpc", "greedy", "presses", "N_a mpc / N_a greedy"),
        ("mpc", "greedy", "duration_s", "T mpc / T greedy"),
        ("mpc", "oracle", "presses", "N_a mpc / N_a oracle (the bound, simulation only)"),
    ):
        if v(a, m).size and v(b, m).size:
            med, wins, n = paired(a, b, m)
            out.append(
                f"- {what}: ratio of means {v(a, m).mean() / v(b, m).mean():.2f}, "
                f"median per-seed ratio {med:.2f} (≤ on {wins}/{n} seeds)"
            )
    return out


def run(seeds: int = 20, workers: int | None = None) -> str:
    from pinsa.bench.table1 import BenchJob, run_bench

    out = out_dir("bench_table1")
    # bench_learning's predictor (run before this one by `make bench`), else bench_paper's;
    # without either, run_bench collects and trains one itself
    model = earlier_predictor()
    t0 = time.perf_counter()
    result = run_bench(
        BenchJob(
            strategies=PAPER + BEYOND,
            seeds=seeds,
            timing="paper",
            workers=workers,
            out_dir=out,
            model_path=model,
        )
    )
    wall = time.perf_counter() - t0
    paper_only = [r for r in result.rows if r.strategy in PAPER]
    paper_wall = sum(r.wall_s for r in paper_only)
    lines = [
        f"## Table 1, reproduced over {seeds} seeds (`bench_table1`)",
        "",
        f"Timing profile `paper`; seeds 0-{seeds - 1}, the same doughs for every strategy; "
        f"nn-greedy's predictor: `{model or 'trained by run_bench on collection seed 1000'}` "
        f"(doughs disjoint from the benchmark's). "
        f"Files: `{out}/` (results.json, table1.md, table1.png, fig6_*.png, fig7_*.png).",
        "",
        *(
            f"- {line}" if line.split(" ", 1)[0] in CLAIM_STARTS else line
            for line in result.summary().split("\n", 1)[1].rsplit("\n", 2)[0].splitlines()
        ),
        "",
        "Ratios (paired by seed):",
        "",
        *_ratio_lines(result.rows),
        "",
        f"Wall time: {wall:.0f} s for all {len(result.rows)} episodes "
        f"({f'the predictor reused: {model}' if model else 'predictor made here'}); "
        f"the paper's four strategies' episodes "
        f"took {paper_wall:.0f} s of worker time in all, "
        f"{paper_wall / max(1, len(paper_only)):.1f} s per episode.",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
