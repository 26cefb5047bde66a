"""One engine under every driver: this tree against the tree before it, side by side.

The drivers that used to run their own episode loops (the model Gymnasium env, ``pinsa collect
--backend model``) now run ``pinsa.loop.Flattening`` on the model station. This measures both
trees in the same run, alternating, on one core each: the model env's steps per second (Greedy
through ``pinsa.gym.GreedyPolicy``, seeds 0-4, time in ``step`` only) and collect's model presses
per second (3 collections of 200 presses, seeds 101-103), and where the time of a model env step
goes now. An untimed first episode loads whatever is compiled before the timing starts. The
tree before is a git revision (``BEFORE``, the commit before the engine), checked out into a
temporary worktree; each measurement runs in a fresh interpreter with that tree's ``src`` first
on the path.

Run: ``python benchmarks/bench_engine.py [--before REV] [--rounds N]`` (about 3 min).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import ROOT, machine

# isort: split
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

#: The last commit before the engine (issue 23): the loop's private _Run, the env's own loop.
BEFORE = "05e596a"
ROUNDS = 3
#: The core each measurement is pinned to (the last one: the first is the busiest).
CORE = (os.cpu_count() or 1) - 1

#: Greedy on the model env, seeds 0-4 after an untimed first episode (compiled code loads, or
#: compiles, on its first call): ``steps`` and ``step_s``, the time in ``step``.
_GREEDY_STEPS = r"""
env = pg.DoughFlattenModelEnv()
policy = pg.GreedyPolicy(env.mapping)
obs, info = env.reset(seed=99)
for _ in range(3):
    obs, *_, info = env.step(policy(obs, info))
spent.clear()
steps, step_s = 0, 0.0
for seed in range(5):
    obs, info = env.reset(seed=seed)
    done = False
    while not done:
        action = policy(obs, info)
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        step_s += time.perf_counter() - t0
        steps += 1
        done = terminated or truncated
"""

_MEASURE = (
    r"""
import json, os, statistics, sys, tempfile, time
from pathlib import Path
os.sched_setaffinity(0, {int(sys.argv[1])})
import collections
import pinsa.gym as pg
from pinsa.learning.collect import CollectJob, run_collect
spent = collections.Counter()  # nothing is timed by part here

"""
    + _GREEDY_STEPS
    + r"""
rates = []
for seed in (101, 102, 103):
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run_collect(CollectJob(out_path=Path(d) / "c.h5", presses=200, seed=seed, backend="model"))
        rates.append(200 / (time.perf_counter() - t0))
print("RESULT " + json.dumps({"env": steps / step_s, "steps": steps,
                              "collect": statistics.median(rates)}))
"""
)

_PARTS = (
    r"""
import collections, json, os, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
import pinsa.gym as pg
import pinsa.loop as loop
from pinsa.perception.field import FieldPerception
from pinsa.sim.model import FieldCamera, ModelRobot

spent = collections.Counter()
def timed(owner, name, key):
    f = getattr(owner, name)
    def g(*a, **k):
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            spent[key] += time.perf_counter() - t0
    setattr(owner, name, g)
timed(ModelRobot, "_press", "the press (Dough.press)")
timed(FieldPerception, "measure", "measure() of the field's cloud")
timed(pg, "height_map", "the observation (height_map)")
timed(FieldCamera, "_capture", "the field's cloud (capture)")
timed(loop, "roi_edge", "the ROI-edge rule")
timed(loop, "measured_shape", "the final shape (once an episode)")
"""
    + _GREEDY_STEPS
    + r"""
total = step_s
print("RESULT " + json.dumps({"total": total / steps, **{k: v / steps for k, v in spent.items()}}))
"""
)


def _result(src: Path, script: str) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    done = subprocess.run(
        [sys.executable, "-c", script, str(CORE)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=1800,
    )
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
    result: dict[str, float] = json.loads(line.removeprefix("RESULT "))
    return result


def _worktree(rev: str, folder: Path) -> Path:
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(folder), rev],
        check=True,
        capture_output=True,
    )
    return folder


def run(before: str = BEFORE, rounds: int = ROUNDS) -> str:
    """The Markdown section: both trees' speeds, side by side, and where a step goes now."""
    with tempfile.TemporaryDirectory() as tmp:
        old = _worktree(before, Path(tmp) / "before")
        try:
            runs: dict[str, list[dict[str, float]]] = {"before": [], "after": []}
            for _ in range(rounds):
                runs["before"].append(_result(old / "src", _MEASURE))
                runs["after"].append(_result(ROOT / "src", _MEASURE))
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                check=False,
                capture_output=True,
            )
    parts = _result(ROOT / "src", _PARTS)

    def med(tree: str, key: str) -> float:
        return statistics.median(r[key] for r in runs[tree])

    rows = [
        "| | before | after | after / before |",
        "|---|---|---|---|",
    ]
    for key, label, unit in (
        ("env", "model env, Greedy, seeds 0-4", "steps/s"),
        ("collect", "collect --backend model, 3 x 200 presses", "presses/s"),
    ):
        b, a = med("before", key), med("after", key)
        rows.append(f"| {label} | {b:.0f} {unit} | {a:.0f} {unit} | {a / b:.2f} |")
    steps = (int(med("before", "steps")), int(med("after", "steps")))
    total = parts.pop("total")
    split = [
        "| part of a model env step (after) | ms | share |",
        "|---|---|---|",
        *(
            f"| {k} | {1000 * v:.3f} | {v / total:.0%} |"
            for k, v in sorted(parts.items(), key=lambda kv: -kv[1])
        ),
        f"| the engine and the env around them | {1000 * (total - sum(parts.values())):.3f} | "
        f"{(total - sum(parts.values())) / total:.0%} |",
        f"| **a step** | **{1000 * total:.3f}** | |",
    ]
    return "\n".join(
        [
            "## One engine under every driver, before and after (`bench_engine`)",
            "",
            f"This tree against `{before}` (the commit before the engine), {rounds} rounds "
            f"alternating, medians, each measurement pinned to core {CORE}. Episodes: {steps[0]} "
            f"model env steps before, {steps[1]} after (the env now reads the state as the "
            "station's perception measures it, so its doughs end at other presses).",
            "",
            *rows,
            "",
            *split,
            "",
            f"Machine: {machine()}. Command: `python benchmarks/bench_engine.py`.",
        ]
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default=BEFORE, help="the git revision to compare with")
    parser.add_argument("--rounds", type=int, default=ROUNDS)
    args = parser.parse_args()
    print(run(args.before, args.rounds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
