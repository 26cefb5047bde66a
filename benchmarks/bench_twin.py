"""What model error costs the twin planner, on the same seeds.

twin-search planning with the simulator's dough parameters, against twin-search planning with
deliberately wrong ones.

Run: ``python benchmarks/bench_twin.py`` (or ``make bench``).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
import common  # noqa: F401

# isort: split
import dataclasses
import statistics

# (label, overrides of DoughParams for the planner's model only)
MODELS: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = (
    ("the simulator's parameters", ()),
    ("spring-back 0.30 (true 0.15)", (("spring_back", 0.30),)),
    ("spring-back 0.05 (true 0.15)", (("spring_back", 0.05),)),
    ("flow along the hand 0.5 (true 0.95)", (("axial_flow", 0.5),)),
    ("yield slope 1.0 (true 2.0)", (("max_slope", 1.0),)),
)


def _episode(task: tuple[str, tuple[tuple[str, float], ...], int]) -> tuple[str, int, int, float]:
    from pinsa.config import load_station
    from pinsa.run import simulate_episode

    strategy, overrides, seed = task
    config = load_station(None)
    model = dataclasses.replace(config.dough, **dict(overrides)) if overrides else None
    ep = simulate_episode(config, strategy, seed, dough_model=model).episode
    return repr((strategy, overrides)), seed, ep.presses, ep.duration_s


def run(seeds: int = 8, workers: int | None = None) -> str:
    from pinsa.bench.executor import make_executor

    tasks = [("greedy", (), s) for s in range(seeds)]
    tasks += [("twin-search", o, s) for _, o in MODELS for s in range(seeds)]
    got: dict[str, dict[int, tuple[int, float]]] = {}
    for key, seed, presses, t in make_executor(workers).imap_unordered(_episode, tasks):
        got.setdefault(key, {})[seed] = (presses, t)
    greedy = got[repr(("greedy", ()))]
    lines = [
        "## The twin planner under model error (`bench_twin`)",
        "",
        f"twin-search on seeds 0-{seeds - 1} (timing `paper`), its dough model right or wrong; "
        "the simulated dough always has the shipped parameters. Greedy on the same seeds: "
        f"N_a {statistics.mean(v[0] for v in greedy.values()):.1f}, "
        f"T {statistics.mean(v[1] for v in greedy.values()):.0f} s.",
        "",
        "| planner's model | N_a mean | T mean [s] | N_a / greedy (median per seed) "
        "| T / greedy (median per seed) |",
        "|---|---|---|---|---|",
    ]
    for label, overrides in MODELS:
        mine = got[repr(("twin-search", overrides))]
        lines.append(
            f"| {label} | {statistics.mean(v[0] for v in mine.values()):.1f} "
            f"| {statistics.mean(v[1] for v in mine.values()):.0f} "
            f"| {statistics.median(mine[s][0] / greedy[s][0] for s in mine):.2f} "
            f"| {statistics.median(mine[s][1] / greedy[s][1] for s in mine):.2f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
