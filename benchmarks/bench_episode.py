"""One simulated Greedy episode: wall-clock time against the simulated station time.

Run: ``python benchmarks/bench_episode.py`` (or ``make bench``).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
import common  # noqa: F401

# isort: split
import statistics
import time


def run(seeds: tuple[int, ...] = (0, 1, 2)) -> str:
    from pinsa.config import load_station
    from pinsa.run import simulate_episode

    config = load_station(None)
    rows = []
    for timing in ("paper", "measured"):
        for seed in seeds:
            t0 = time.perf_counter()
            ep = simulate_episode(config, "greedy", seed, timing).episode
            wall = time.perf_counter() - t0
            rows.append((timing, seed, ep.outcome, ep.presses, ep.n_scans, ep.duration_s, wall))
    lines = [
        "## One simulated Greedy episode (`bench_episode`)",
        "",
        "Wall-clock time of a whole episode (station build, calibration, every render, "
        "segmentation and press) against the time the simulated station reports.",
        "",
        "| timing | seed | outcome | N_a | scans | simulated T [s] | wall [s] | speed-up | "
        "wall per scan [ms] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for timing, seed, outcome, n_a, scans, sim_s, wall in rows:
        lines.append(
            f"| {timing} | {seed} | {outcome} | {n_a} | {scans} | {sim_s:.1f} | {wall:.2f} "
            f"| {sim_s / wall:.0f}x | {1000 * wall / scans:.0f} |"
        )
    lines.append("")
    for timing in ("paper", "measured"):
        mine = [r for r in rows if r[0] == timing]
        lines.append(
            f"- `{timing}`: median {statistics.median(r[6] for r in mine):.2f} s wall for "
            f"{statistics.median(r[5] for r in mine):.0f} s simulated "
            f"({statistics.median(r[5] / r[6] for r in mine):.0f}x faster than real time)."
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
