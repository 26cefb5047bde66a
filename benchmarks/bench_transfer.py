"""Issue 25: does a planner's win transfer to a dough its model does not contain?

Run: ``python benchmarks/bench_transfer.py [--seeds 8] [--workers 2] [--worlds ...]`` (or
``python benchmarks/run_all.py --only bench_transfer``; the 3D world needs ``pinsa[mpm]``).

Every planner on the 3D MPM dough (``--world mpm``, ``pinsa.dough.mpm``: an elasto-plastic
continuum no planner's model contains) beside the height-field worlds (``default``: the
planners' own physics; ``varied``, ``creep``, ``sticky-stiff``: the same model with other
numbers in it), on paired seeds 0..N-1, timing ``paper``, the fast renderer and bench_robust's
oblong target (so the shape columns are comparable):

- the paper's four strategies (nn-greedy where an earlier benchmark trained its predictor),
  twin-search and its online refit, ``mpc`` and the robust planners on the shipped model;
- ``mpc (fitted)`` / ``mpc (learned)``: mpc on the physics fitted to (on the network learned
  from) presses made in that world: bench_dynamics' files where they are, else (fitted only)
  100 presses collected here (bench_robust's rule);
- the ``oracle`` on the height-field worlds (it plans on copies of the truth: on the 3D world a
  copy is an MPM state and each candidate an MPM press, minutes a plan, so it is left out).

Per world: the table (bench_robust's columns, and *promise*: what the planner's model promised
for the presses the planner chose over what the world delivered, loss of area above H_th,
``pinsa.dough.promise``), the ranking by presses then time, and per planner the share of its
advantage over Greedy it keeps on the 3D world: ``(1 - N/N_greedy on mpm) / (1 - N/N_greedy on
default)``. Journaled in ``out/bench_transfer/WORLD*/``: a second run resumes.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import earlier_predictor, out_dir

# isort: split
import argparse
import math
import shutil
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from bench_robust import Row, _bench, _fitted, _paired, _rows, _station, _table, promise

OUT = out_dir("bench_transfer")
DYNAMICS = out_dir("bench_dynamics")
THREE_D = "mpm"
#: what a run does per world: the planners on the shipped model, mpc on the world's own models
PARTS = ("planners", "models")
#: read the journals only, run nothing (``--journaled``: a report of what is done so far)
JOURNALED = False
#: run only these planners (``--planners``; empty: all): rows of one planner made again
ONLY: tuple[str, ...] = ()
HEIGHT_FIELD = ("default", "varied", "creep", "sticky-stiff")
#: in table order; the ones this tree does not register are left out (and said so)
PLANNERS = (
    "greedy",
    "nn-greedy",
    "human-like",
    "greedy-random",
    "twin-search",
    "twin-search-online",
    "mpc",
    "mpc-robust",
    "oracle",
)


def _registered(names: tuple[str, ...]) -> tuple[tuple[str, ...], list[str]]:
    from pinsa.names import known_strategies

    kept = tuple(n for n in names if n in known_strategies())
    return kept, [f"{n} left out: not registered in this tree" for n in names if n not in kept]


def _episodes(
    strategies: tuple[str, ...], world: str, seeds: int, workers: int | None, **kw: Any
) -> Any:
    """Run (resuming) the episodes, or with ``JOURNALED`` set only read what the journal holds."""
    if not JOURNALED:
        return _bench(strategies, world, seeds, workers, **kw)
    from pinsa.bench.table1 import BenchJournal

    path = Path(kw["out_dir"]) / "episodes.jsonl"
    done = BenchJournal.finished(path) if path.exists() else {}
    rows = [r for (s, k), r in sorted(done.items()) if s in strategies and k < seeds]
    return SimpleNamespace(rows=rows)


def _common_seeds(rows: list[Row]) -> list[Row]:
    """The rows of the seeds every label of the world has (the comparisons are paired)."""
    labels = {r.label for r in rows}
    seeds = [k for k in {r.seed for r in rows} if {r.label for r in rows if r.seed == k} == labels]
    return [r for r in rows if r.seed in seeds]


def _models(world: str) -> tuple[list[tuple[str, Path]], list[str]]:
    """The world's fitted and learned models, as this benchmark first took them.

    bench_dynamics' files are copied into ``out/bench_transfer/models/`` the first time, so its
    next run (which writes them anew) does not invalidate the journals made with these; delete
    that folder to take new ones. No fitted file: 100 presses are collected and fitted here.
    """
    kept = OUT / "models"
    models, notes = [], []
    for tag, ext in (("fitted", "toml"), ("learned", "pt")):
        name = f"{world}_{tag}.{ext}"
        if not (kept / name).exists() and (DYNAMICS / name).exists():
            kept.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(DYNAMICS / name, kept / name)
        if (kept / name).exists():
            models.append((tag, kept / name))
            notes.append(f"{tag} model: bench_dynamics' ({kept / name})")
        elif tag == "fitted":
            path, how = _fitted(world)
            models.append((tag, path))
            notes.append(f"fitted model: {how}")
        else:
            notes.append("mpc (learned) left out: no learned model from bench_dynamics")
    return models, notes


def world_rows(
    world: str, seeds: int, workers: int | None, parts: tuple[str, ...] = PARTS
) -> tuple[list[Row], list[str]]:
    """Every planner, and mpc on the world's own models, in one world; notes on what is not."""
    from pinsa.config import TaskConfig

    th = TaskConfig.height_threshold_m
    planners, notes = _registered(tuple(p for p in PLANNERS if not ONLY or p in ONLY))
    predictor = earlier_predictor()
    if predictor is None:
        planners = tuple(p for p in planners if p != "nn-greedy")
        notes.append("nn-greedy left out: no predictor from an earlier benchmark")
    if world == THREE_D:
        planners = tuple(p for p in planners if p != "oracle")
        notes.append("oracle left out: it would press MPM copies of the truth for every candidate")
    rows: list[Row] = []
    if "planners" in parts:
        folder = OUT / world
        res = _episodes(
            planners, world, seeds, workers, out_dir=folder, station_path=_station(folder),
            model_path=predictor,
        )  # fmt: skip
        rows += _common_seeds(_rows(res, {}, th))
    if "models" in parts:
        models, more = _models(world)
        notes += more
        for tag, path in models:
            sub = OUT / f"{world}_{tag}"
            res = _episodes(
                ("mpc",), world, seeds, workers, out_dir=sub, station_path=_station(sub),
                dough_model=str(path),
            )  # fmt: skip
            rows += _rows(res, {"mpc": f"mpc ({tag})"}, th)
    return rows, notes


def ranking(rows: list[Row]) -> list[str]:
    """Labels best first: the most episodes truly flat, then the fewest presses, then time.

    A planner that ends fewer doughs truly flat ranks below one that ends more, whatever its
    presses: failing must never look better than flattening.
    """
    import numpy as np

    labels = list(dict.fromkeys(r.label for r in rows))

    def key(label: str) -> tuple[float, float, float]:
        rs = [r for r in rows if r.label == label]
        flat = sum(r.truly_flat for r in rs) / len(rs)
        presses = float(np.mean([r.presses for r in rs]))
        return (-flat, presses, float(np.mean([r.duration_s for r in rs])))

    return sorted(labels, key=key)


def transfer_lines(results: dict[str, list[Row]]) -> list[str]:
    """Per planner: N/Greedy and T/Greedy and the promise on each world; the advantage kept."""
    worlds = list(results)
    labels = [s for s in dict.fromkeys(r.label for rs in results.values() for r in rs)]
    head = "| planner | " + " | ".join(f"`{w}` N / T / promise" for w in worlds)
    out = [head + " | advantage kept on `mpm` |", "|---|" + "---|" * (len(worlds) + 1)]
    for label in labels:
        cells = []
        for w in worlds:
            n = _paired(results[w], label, "greedy", "presses")[0]
            t = _paired(results[w], label, "greedy", "duration_s")[0]
            p = promise(results[w], label)
            cells.append("–" if math.isnan(n) else f"{n:.2f} / {t:.2f} / {p:.2f}")
        kept = "–"
        if THREE_D in results and "default" in results and label != "greedy":
            own = 1 - _paired(results["default"], label, "greedy", "presses")[0]
            there = 1 - _paired(results[THREE_D], label, "greedy", "presses")[0]
            if math.isfinite(own) and math.isfinite(there) and own > 0:
                kept = f"{there / own:.2f}"
        out.append(f"| {label} | " + " | ".join(cells) + f" | {kept} |")
    return out


def targets(rows: list[Row]) -> list[str]:
    """The issue's targets on the 3D world, for every planner beyond the paper's."""

    def say(ok: bool) -> str:
        return "✓" if ok else "✗"

    out = []
    for label in dict.fromkeys(r.label for r in rows):
        if not label.startswith(("mpc", "twin-search")):
            continue
        n = _paired(rows, label, "greedy", "presses")[0]
        t = _paired(rows, label, "greedy", "duration_s")[0]
        rs = [r for r in rows if r.label == label]
        flat = sum(r.truly_flat for r in rs) / len(rs)
        p = promise(rows, label)
        checks = [n <= 0.65, t <= 0.40, flat >= 0.95, abs(p - 1.0) <= 0.10]
        verdict = "all hold" if all(checks) else f"{sum(checks)} of {len(checks)} hold"
        out.append(
            f"- {label}: N_a {n:.2f}x Greedy {say(checks[0])}, T {t:.2f}x {say(checks[1])}, "
            f"truly flat {flat:.0%} {say(checks[2])}, promise {p:.2f}x delivered "
            f"{say(checks[3])}: **{verdict}**"
        )
    return out


def figure(results: dict[str, list[Row]], path: Path) -> None:
    """N_a / Greedy and the promise ratio of every planner, per world."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    worlds = list(results)
    labels = [s for s in dict.fromkeys(r.label for rs in results.values() for r in rs)]
    labels = [s for s in labels if s != "greedy"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    width = 0.8 / len(labels)
    for ax, title in ((axes[0], "N_a / Greedy's"), (axes[1], "promised / delivered")):
        for k, label in enumerate(labels):
            if title.startswith("N_a"):
                v = [_paired(results[w], label, "greedy", "presses")[0] for w in worlds]
            else:
                v = [promise(results[w], label) for w in worlds]
            x = np.arange(len(worlds)) + (k - len(labels) / 2 + 0.5) * width
            ax.bar(x, v, width, label=label)
        ax.axhline(1.0, color="k", lw=0.8)
        if title.startswith("N_a"):
            ax.axhline(0.65, color="r", lw=0.8, ls="--")
        ax.set_xticks(np.arange(len(worlds)), worlds)
        ax.set_title(title + " (paired by seed)" + ("; red: the target" if "N_a" in title else ""))
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=(len(names) + 1) // 2, fontsize=8)
    fig.tight_layout(rect=(0, 0.14, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def run(
    seeds: int = 8,
    workers: int | None = 2,
    worlds: tuple[str, ...] = (),
    parts: tuple[str, ...] = PARTS,
) -> str:
    t0 = time.perf_counter()
    chosen = worlds or (*HEIGHT_FIELD, THREE_D)
    results: dict[str, list[Row]] = {}
    notes: dict[str, list[str]] = {}
    for world in chosen:
        results[world], notes[world] = world_rows(world, seeds, workers, parts)
    wall = time.perf_counter() - t0
    picture = Path("benchmarks/figures/bench_transfer.png")
    figure(results, picture)
    lines = [
        "## Planning on a dough its model does not contain (`bench_transfer`)",
        "",
        f"Seeds 0-{seeds - 1} per world, paired; timing `paper`, the fast renderer, bench_robust's "
        "target. `mpm` is the 3D MLS-MPM dough (`pinsa.dough.mpm`); the others are the "
        "height-field model (`default` is the planners' own physics). Each cell: N_a over "
        "Greedy's, T over Greedy's (ratios of means, paired by seed) and the promise (what the "
        "planner's model promised for its presses, loss of area above H_th, over what the "
        "world delivered; 1 on the model's own physics). *Advantage kept*: (1 - N_a ratio on "
        "`mpm`) / (1 - N_a ratio on `default`).",
        "",
        f"![N_a over Greedy's and the promise per world]({picture.as_posix()})",
        "",
        *transfer_lines(results),
        "",
    ]
    if THREE_D in results:
        lines += ["Targets on the 3D world (✓ holds, ✗ does not):", "", *targets(results[THREE_D])]
        lines.append("")
    for world, rows in results.items():
        lines += _table(world, rows)
        rank = ", ".join(ranking(rows))
        lines += ["", f"- ranking (truly flat first, then presses, then time): {rank}"]
        lines += [*(f"- {n}" for n in notes[world]), ""]
    worker_s = sum(r.wall_s for rs in results.values() for r in rs)
    n = sum(len(r) for r in results.values())
    lines.append(
        f"Worker time of all {n} episodes: {worker_s:.0f} s; this run's wall time: {wall:.0f} s "
        "(episodes already journaled are not run again)."
    )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--worlds", nargs="*", default=())
    parser.add_argument("--parts", nargs="*", default=PARTS, choices=PARTS)
    parser.add_argument("--planners", nargs="*", default=(), help="only these (default: all)")
    parser.add_argument("--journaled", action="store_true", help="report the journals, run none")
    args = parser.parse_args()
    JOURNALED = args.journaled
    ONLY = tuple(args.planners)
    print(run(args.seeds, args.workers, tuple(args.worlds), tuple(args.parts)))
