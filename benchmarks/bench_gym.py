"""Steps per second of the Gymnasium environments (``pinsa.gym``), on one core.

Run: ``python benchmarks/bench_gym.py`` (or ``make bench``; needs the ``gym`` extra).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import station_with

# isort: split
import os
import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def one_core() -> Iterator[str]:
    """Pin this process to one core meanwhile (where the OS allows it), then put it back."""
    getter = getattr(os, "sched_getaffinity", None)
    setter = getattr(os, "sched_setaffinity", None)
    if getter is None or setter is None:
        yield "not pinned (no sched_setaffinity)"
        return
    before = getter(0)
    core = min(before)
    setter(0, {core})
    try:
        yield f"pinned to core {core}"
    finally:
        setter(0, before)


def _episodes(
    env: Any, policy: Callable[[Any, dict[str, Any]], Any], seeds: range, max_steps: int
) -> tuple[int, float, float]:
    """(steps, seconds in step, seconds in reset) over one episode per seed."""
    steps, step_s, reset_s = 0, 0.0, 0.0
    for seed in seeds:
        t0 = time.perf_counter()
        obs, info = env.reset(seed=seed)
        reset_s += time.perf_counter() - t0
        for _ in range(max_steps):
            t0 = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(policy(obs, info))
            step_s += time.perf_counter() - t0
            steps += 1
            if terminated or truncated:
                break
    return steps, step_s, reset_s


def _row(name: str, runs: list[tuple[int, float, float]], episodes: int) -> str:
    steps = statistics.median(r[0] for r in runs)
    per_step = statistics.median(r[0] / r[1] for r in runs)
    overall = statistics.median(r[0] / (r[1] + r[2]) for r in runs)
    reset_ms = statistics.median(1000 * r[2] / episodes for r in runs)
    return f"| {name} | {steps:.0f} | {per_step:,.1f} | {overall:,.1f} | {reset_ms:,.0f} |"


def run(repeats: int = 3) -> str:
    try:
        import gymnasium
    except ImportError:
        return (
            "## Gymnasium environments (`bench_gym`)\n\n"
            "Skipped: gymnasium is not installed (`pip install -e '.[gym]'`).\n"
        )
    import pinsa.gym as pg

    rows = []
    with one_core() as pinned:
        model = gymnasium.make(pg.MODEL_ENV_ID)
        greedy = pg.GreedyPolicy(model.unwrapped.mapping)
        model.action_space.seed(0)

        def sample(obs: Any, info: dict[str, Any]) -> Any:
            return model.action_space.sample()

        for name, policy in (("greedy", greedy), ("random", sample)):
            runs = [_episodes(model, policy, range(10), 1000) for _ in range(repeats)]
            rows.append(_row(f"`{pg.MODEL_ENV_ID}`, {name}, 10 episodes", runs, 10))
        model.close()
        for renderer in ("mujoco", "fast"):
            cfg = station_with(camera={"renderer": renderer})
            station = gymnasium.make(pg.STATION_ENV_ID, config=cfg)
            policy = pg.GreedyPolicy(station.unwrapped.mapping)
            runs = [_episodes(station, policy, range(1), 5) for _ in range(repeats)]
            station.close()
            rows.append(_row(f"`{pg.STATION_ENV_ID}`, greedy, renderer `{renderer}`", runs, 1))
    lines = [
        "## Gymnasium environments (`bench_gym`)",
        "",
        f"One process, {pinned}, median of {repeats} runs. *step/s*: steps over the time in "
        "`step`; *with resets*: over `step` and `reset` together. A model step is one "
        "`Dough.press` (most of it) and the true field binned into the 64 x 64 map; a "
        "station step is the loop's press, Home and scan (render, segmentation, measure); "
        "a station reset builds the MuJoCo scene, connects, calibrates and scans (5 steps "
        "a run).",
        "",
        "| env, policy | steps a run | step/s | with resets | ms per reset |",
        "|---|---|---|---|---|",
        *rows,
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
