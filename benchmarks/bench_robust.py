"""Every strategy on every simulated world, against the oracle: does the planning hold?

Run: ``python benchmarks/bench_robust.py [--seeds 20] [--workers 2]`` (or ``python
benchmarks/run_all.py --only bench_robust``). Per world (``pinsa worlds``) it runs ``pinsa
bench`` on seeds 0..N-1, timing ``paper``, with the fast renderer (its frames are MuJoCo's to
within 4 um, bench_fastcam) and ``[task] target_ellipse_m = [0.24, 0.16]`` (a 24 x 16 cm
oblong pinsa, about the area a 25 mm thick dough of these balls covers):

- the paper's four strategies, twin-search, ``mpc``, ``mpc-robust`` and the ``oracle``. The
  strategies that take a model are given the shipped one, built for the default world:
  nn-greedy's predictor was trained there, mpc, mpc-robust and twin-search press the shipped
  physics (mpc-robust variants of it too, ``pinsa.strategies.robust``);
- ``mpc (fitted)``: mpc on the physics fitted to presses made in that world
  (``bench_dynamics``'s ``WORLD_fitted.toml`` when it is there, else 100 presses collected
  here and fitted); ``mpc (learned)``: on bench_dynamics' learned model, when it is there;
- ``mpc (shape W)``: mpc with ``[planner] shape_weight = W``: flat and oblong (W = 1; on the
  default world, where the IoU target is, W = 3 too).

Every table has the ratio of what the shipped model promised for each planner's presses to
what the world delivered (the loss of area above H_th, summed over the presses,
``pinsa.dough.promise``): a planner that wins only where it is far from 1 wins on its model.

Every row is journaled (``out/bench_robust/WORLD*/episodes.jsonl``): a second run resumes.
The comparisons are paired by seed: the same dough, camera noise and faults for every
strategy of a world.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import earlier_predictor, out_dir, station_file, station_with

# isort: split
import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

OUT = out_dir("bench_robust")
DYNAMICS = out_dir("bench_dynamics")
STRATEGIES = (
    "greedy",
    "nn-greedy",
    "human-like",
    "greedy-random",
    "twin-search",
    "mpc",
    "mpc-robust",
    "oracle",
)
TARGET_M = (0.24, 0.16)
#: presses collected in a world to fit its model when bench_dynamics has not (its learning curve:
#: 100 presses give the held-out error of 480 within 2 %)
FIT_PRESSES = 100
FIT_SEED = 11
FIT_EVALUATIONS = 60
#: mpc's ``[planner] shape_weight`` runs: 1 on every world, 3 too on the default world, where
#: the IoU target is
SHAPE_WEIGHTS = (1.0, 3.0)


@dataclass(frozen=True)
class Row:
    """One episode, as the tables read it."""

    label: str
    seed: int
    presses: int
    duration_s: float
    scans: int
    true_height_m: float
    truly_flat: bool
    iou: float
    area_m2: float
    aspect: float
    thickness_m: float
    wall_s: float
    promised_m2: float = math.nan
    delivered_m2: float = math.nan


def _station(folder: Path, planner: dict[str, float] | None = None) -> Path:
    """One run's station, in its folder: the fast renderer, the oblong target, ``[planner]``.

    A file, as run_bench's workers load the station from one.
    """
    config = station_with(
        camera={"renderer": "fast"}, task={"target_ellipse_m": TARGET_M}, planner=planner or {}
    )
    return station_file(config, folder, "benchmarks/bench_robust.py: this run's station")


def _fitted(world: str) -> tuple[Path, str]:
    """The physics fitted in ``world``: bench_dynamics' file, or made here from 100 presses."""
    cached = DYNAMICS / f"{world}_fitted.toml"
    if cached.exists():
        return cached, "bench_dynamics' fit (480 training presses)"
    from pinsa.learning.collect import CollectJob, parts_dir_for, run_collect
    from pinsa.learning.dataset import load_dataset
    from pinsa.learning.fit import fit_physical, press_maps
    from pinsa.learning.fit_job import dataset_model
    from pinsa.learning.model_file import physical_model_toml

    data = OUT / "models" / f"{world}.h5"
    path = OUT / "models" / f"{world}_fitted.toml"
    if not path.exists():
        data.parent.mkdir(parents=True, exist_ok=True)
        if not data.exists():
            job = CollectJob(
                out_path=data,
                presses=FIT_PRESSES,
                seed=FIT_SEED,
                world=world,
                resume=parts_dir_for(data).exists(),
            )
            run_collect(job)
        dataset = load_dataset(data)
        default = dataset_model(dataset, str(data))
        fit = fit_physical(press_maps(dataset, default.dough), default, FIT_EVALUATIONS)
        path.write_text(physical_model_toml(fit.model, {"label": "fitted"}))
    return path, f"fitted here on {FIT_PRESSES} presses (collection seed {FIT_SEED})"


def _rows(result: Any, label_of: dict[str, str], th: float) -> list[Row]:
    rows = []
    for r in result.rows:
        rows.append(
            Row(
                label=label_of.get(r.strategy, r.strategy),
                seed=r.seed,
                presses=r.presses,
                duration_s=r.duration_s,
                scans=r.scans,
                true_height_m=r.true_final_height_m,
                truly_flat=r.outcome == "flat" and r.true_final_height_m <= th,
                iou=r.true_iou if r.true_iou is not None else math.nan,
                area_m2=r.true_footprint_area_m2,
                aspect=r.true_aspect_ratio,
                thickness_m=r.true_thickness_std_m,
                wall_s=r.wall_s,
                promised_m2=r.promised_m2,
                delivered_m2=r.delivered_m2,
            )
        )
    return rows


def _bench(strategies: tuple[str, ...], world: str, seeds: int, workers: int | None, **kw: Any):
    from pinsa.bench.table1 import BenchJob, run_bench

    return run_bench(
        BenchJob(
            strategies=strategies,
            seeds=seeds,
            timing="paper",
            workers=workers,
            world=world,
            resume=True,
            **kw,
        )
    )


def world_rows(world: str, seeds: int, workers: int | None) -> tuple[list[Row], list[str]]:
    """Every strategy and model variant in one world; notes on where the models came from."""
    notes = []
    folder = OUT / world
    station = _station(folder)
    predictor = earlier_predictor(OUT / "predictor" / "model.pt")
    strategies = STRATEGIES if predictor is not None else (*STRATEGIES[:1], *STRATEGIES[2:])
    if predictor is None:
        notes.append("nn-greedy left out: no predictor from an earlier benchmark")
    from pinsa.config import TaskConfig

    th = TaskConfig.height_threshold_m  # the stations here keep the default H_th
    main = _bench(
        strategies, world, seeds, workers, out_dir=folder, station_path=station,
        model_path=predictor,
    )  # fmt: skip
    rows = _rows(main, {}, th)
    fitted, how = _fitted(world)
    notes.append(f"fitted model: {how}")
    fit_dir = OUT / f"{world}_fitted"
    res = _bench(
        ("mpc",), world, seeds, workers, out_dir=fit_dir, station_path=_station(fit_dir),
        dough_model=str(fitted),
    )  # fmt: skip
    rows += _rows(res, {"mpc": "mpc (fitted)"}, th)
    learned = DYNAMICS / f"{world}_learned.pt"
    if learned.exists():
        learn_dir = OUT / f"{world}_learned"
        res = _bench(
            ("mpc",), world, seeds, workers, out_dir=learn_dir,
            station_path=_station(learn_dir), dough_model=str(learned),
        )  # fmt: skip
        rows += _rows(res, {"mpc": "mpc (learned)"}, th)
    else:
        notes.append("mpc (learned) left out: no learned model from bench_dynamics")
    for weight in SHAPE_WEIGHTS if world == "default" else SHAPE_WEIGHTS[:1]:
        tag = "" if weight == SHAPE_WEIGHTS[0] else f"_{weight:g}"
        shape_dir = OUT / f"{world}_shape{tag}"
        res = _bench(
            ("mpc",), world, seeds, workers, out_dir=shape_dir,
            station_path=_station(shape_dir, {"shape_weight": weight}),
        )  # fmt: skip
        rows += _rows(res, {"mpc": f"mpc (shape {weight:g})"}, th)
    return rows, notes


def _paired(rows: list[Row], a: str, b: str, metric: str) -> tuple[float, float, int, int]:
    """Ratio of means, median per-seed ratio, seeds where ``a`` <= ``b``, seeds paired."""
    va = {r.seed: getattr(r, metric) for r in rows if r.label == a}
    vb = {r.seed: getattr(r, metric) for r in rows if r.label == b}
    seeds = sorted(set(va) & set(vb))
    if not seeds:
        return math.nan, math.nan, 0, 0
    import numpy as np

    ratios = [va[k] / vb[k] for k in seeds]
    mean = float(np.mean([va[k] for k in seeds]) / np.mean([vb[k] for k in seeds]))
    wins = sum(va[k] <= vb[k] for k in seeds)
    return mean, float(np.median(ratios)), wins, len(seeds)


def promise(rows: list[Row], label: str) -> float:
    """What the shipped model promised for ``label``'s presses over what the world delivered.

    The loss of area above H_th, summed over every press of the label's episodes
    (``pinsa.dough.promise``); > 1: the model over-rated the presses the planner chose.
    """
    rs = [r for r in rows if r.label == label and math.isfinite(r.promised_m2)]
    delivered = sum(r.delivered_m2 for r in rs)
    return sum(r.promised_m2 for r in rs) / delivered if delivered > 0 else math.nan


def _table(world: str, rows: list[Row]) -> list[str]:
    import numpy as np

    labels = list(dict.fromkeys(r.label for r in rows))
    out = [
        f"### World `{world}`",
        "",
        "| strategy | N_a | T [s] | scans | truly flat | true H [mm] | IoU | area [cm²] | aspect "
        "| thickness sd [mm] | N_a / greedy (median, wins) | T / greedy (median, wins) "
        "| N_a / oracle | promised / delivered |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label in labels:
        rs = [r for r in rows if r.label == label]

        def m(attr: str, rs: list[Row] = rs) -> str:
            v = np.array([getattr(r, attr) for r in rs], float)
            return f"{np.nanmean(v):.1f} ± {np.nanstd(v):.1f}"

        n_ratio = _paired(rows, label, "greedy", "presses")
        t_ratio = _paired(rows, label, "greedy", "duration_s")
        o_ratio = _paired(rows, label, "oracle", "presses")
        iou = np.nanmean([r.iou for r in rs])
        aspect = np.nanmean([r.aspect for r in rs])
        flat = sum(r.truly_flat for r in rs)
        out.append(
            f"| {label} | {m('presses')} | {np.mean([r.duration_s for r in rs]):.0f} "
            f"| {np.mean([r.scans for r in rs]):.1f} | {flat}/{len(rs)} "
            f"| {np.mean([r.true_height_m for r in rs]) * 1000:.1f} | {iou:.3f} "
            f"| {np.nanmean([r.area_m2 for r in rs]) * 1e4:.0f} | {aspect:.2f} "
            f"| {np.nanmean([r.thickness_m for r in rs]) * 1000:.1f} "
            f"| {n_ratio[0]:.2f} ({n_ratio[1]:.2f}, {n_ratio[2]}/{n_ratio[3]}) "
            f"| {t_ratio[0]:.2f} ({t_ratio[1]:.2f}, {t_ratio[2]}/{t_ratio[3]}) "
            f"| {o_ratio[0]:.2f} | {promise(rows, label):.2f} |"
        )
    return out


def targets(world: str, rows: list[Row]) -> list[str]:
    """The issue's targets, checked for every planner beyond the paper's in ``world``.

    The targets: N_a <= 0.70x Greedy's and T <= 0.40x (ratios of means, paired by seed), N_a
    within 10 % of the oracle's, >= 95 % of the episodes truly flat; on the default world also
    a mean IoU with the target ellipse at least Greedy's.
    """
    import numpy as np

    def mean(label: str, attr: str) -> float:
        return float(np.nanmean([getattr(r, attr) for r in rows if r.label == label]))

    def say(ok: bool) -> str:
        return "✓" if ok else "✗"

    out = []
    planners = [
        label
        for label in dict.fromkeys(r.label for r in rows)
        if label.startswith(("mpc", "twin-search"))
    ]
    for label in planners:
        n = _paired(rows, label, "greedy", "presses")[0]
        t = _paired(rows, label, "greedy", "duration_s")[0]
        o = _paired(rows, label, "oracle", "presses")[0]
        rs = [r for r in rows if r.label == label]
        flat = sum(r.truly_flat for r in rs) / len(rs)
        checks = [n <= 0.70, t <= 0.40, o <= 1.10, flat >= 0.95]
        line = (
            f"`{world}`, {label}: N_a {n:.2f}x Greedy {say(checks[0])}, T {t:.2f}x "
            f"{say(checks[1])}, N_a {o:.2f}x the oracle's {say(checks[2])}, truly flat "
            f"{flat:.0%} {say(checks[3])} (promised/delivered {promise(rows, label):.2f})"
        )
        if world == "default":
            iou, g = mean(label, "iou"), mean("greedy", "iou")
            checks.append(iou >= g)
            line += f", IoU {iou:.3f} vs Greedy's {g:.3f} {say(checks[-1])}"
        verdict = "all hold" if all(checks) else f"{sum(checks)} of {len(checks)} hold"
        out.append(f"- {line}: **{verdict}**")
    return out


def figure(results: dict[str, list[Row]], path: Path) -> None:
    """N_a and T of every strategy over Greedy's (ratio of means), per world."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    worlds = list(results)
    labels = [s for s in dict.fromkeys(r.label for rs in results.values() for r in rs)]
    labels = [s for s in labels if s != "greedy"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), sharey=False)
    width = 0.8 / len(labels)
    for ax, metric, title in (
        (axes[0], "presses", "N_a / Greedy's"),
        (axes[1], "duration_s", "T / Greedy's"),
    ):
        for k, label in enumerate(labels):
            ratios = [_paired(results[w], label, "greedy", metric)[0] for w in worlds]
            ax.bar(np.arange(len(worlds)) + (k - len(labels) / 2 + 0.5) * width, ratios, width,
                   label=label)  # fmt: skip
        ax.axhline(1.0, color="k", lw=0.8)
        ax.axhline(0.70 if metric == "presses" else 0.40, color="r", lw=0.8, ls="--")
        ax.set_xticks(np.arange(len(worlds)), worlds)
        ax.set_title(title + " (paired by seed; red: the target)")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=(len(names) + 1) // 2, fontsize=8)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def run(seeds: int = 20, workers: int | None = 2) -> str:
    from pinsa.dough.world import HEIGHTFIELD_WORLDS as WORLDS  # the oracle refuses mpm

    t0 = time.perf_counter()
    results: dict[str, list[Row]] = {}
    notes: dict[str, list[str]] = {}
    for world in WORLDS:
        results[world], notes[world] = world_rows(world, seeds, workers)
    wall = time.perf_counter() - t0
    worker_s = sum(r.wall_s for rs in results.values() for r in rs)
    picture = Path("benchmarks/figures/bench_robust.png")
    figure(results, picture)
    lines = [
        "## Planning on worlds it was not built for, against the oracle (`bench_robust`)",
        "",
        f"Seeds 0-{seeds - 1} per world, timing `paper`, the fast renderer, `[task] "
        f"target_ellipse_m = [{TARGET_M[0]}, {TARGET_M[1]}]`; paired by seed. "
        "N_a and T: mean ± std; *truly flat*: the loop ended `flat` and the simulator's true H "
        "<= 25 mm; shape figures are the simulator's true final dough. Ratios: ratio of means "
        "(median of the per-seed ratios, seeds where the strategy was at most Greedy's). "
        "nn-greedy's predictor, mpc's and twin-search's model are the shipped ones, built for "
        "the default world; `mpc (fitted)` and `mpc (learned)` use models identified from "
        "presses in that world (doughs disjoint from these seeds).",
        "",
        f"![N_a and T over Greedy's per world]({picture.as_posix()})",
        "",
        "Targets (✓ holds, ✗ does not), for every planner beyond the paper's:",
        "",
    ]
    for world, rows in results.items():
        lines += targets(world, rows)
    lines.append("")
    for world, rows in results.items():
        lines += _table(world, rows)
        lines += ["", *(f"- {n}" for n in notes[world]), ""]
    n = sum(len(r) for r in results.values())
    lines.append(
        f"Worker time of all {n} episodes: {worker_s:.0f} s ({worker_s / 60 / 2:.0f} min on "
        f"2 workers; an episode resumed from its journal counts its first run's); this run's "
        f"wall time: {wall:.0f} s (the episodes already journaled are not run again)."
    )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    print(run(args.seeds, args.workers))
