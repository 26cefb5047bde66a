"""How much data ``pinsa fit`` needs before its values settle (issue 22, item 8).

The measurement behind ``pinsa.learning.fit_job.MIN_TRAIN_PRESSES`` and ``MIN_TRAIN_DOUGHS``.
In the default simulated world every dough has the simulator's own ``[dough]`` and ``[hand]``
values, so the truth is known. From one dataset of a world (``pinsa collect``: 800 presses,
seed 5), a third of the doughs is held out (``split_doughs``, seed 0); the rest is the pool.
For ``d`` doughs x the first ``p`` presses of each, the fit (``fit_physical``, 200
evaluations, as ``pinsa fit``) runs on up to 4 disjoint sets of ``d`` pool doughs
(replicates), and each fit is judged on the held-out doughs against the default model
(``compare_models``: paired bootstrap, doughs resampled). A (d, p) is *settled* when every
replicate's spring_back, max_slope and axial_flow lie within a fifth of how far the fit on the
whole pool moved each from the shipped value (``SETTLE_SHARE``): the fit's direction and size
are then its data's, not one draw's scatter.

Run: ``python benchmarks/fit_minimum.py [--backend station|model] [--world W] [--data D.h5]``;
one JSON line per fit in ``out/fit_minimum/BACKEND_WORLD.jsonl`` (a run resumes from it), the
table on stdout. ~15 min per world on 2 cores (collecting 800 presses on the station backend
takes 2-6 more). Not a ``bench_*`` module: it backs a constant, it is not a figure
``make bench`` tracks.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import out_dir

# isort: split
import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Any

OUT = out_dir("fit_minimum")
PRESSES = 800
COLLECT_SEED = 5
HELDOUT_FRACTION = 1 / 3
DOUGHS = (1, 2, 4, 8)
PER_DOUGH = (10, 20, 40)
REPLICATES = 4
EVALUATIONS = 200


def _dataset(backend: str, world: str, path: Path | None) -> Path:
    from pinsa.learning.collect import CollectJob, run_collect

    if path is not None:
        return path
    out = OUT / f"{backend}_{world}.h5"
    if not out.exists():
        OUT.mkdir(parents=True, exist_ok=True)
        job = CollectJob(
            out_path=out, presses=PRESSES, seed=COLLECT_SEED, backend=backend, world=world
        )
        run_collect(job)
    return out


def _runs() -> list[tuple[int, int, int]]:
    """(doughs, presses per dough, replicate) in the order they run; the whole pool last."""
    runs = [(d, p, r) for p in PER_DOUGH for d in DOUGHS for r in range(REPLICATES)]
    return [*runs, (0, max(PER_DOUGH), 0)]  # 0: every pool dough


def measure(backend: str, world: str, data: Path | None) -> list[dict[str, Any]]:
    """Every fit of the grid (resumed from the JSON lines file); one row each."""
    from pinsa.learning.dataset import load_dataset
    from pinsa.learning.fit import compare_models, fit_physical, press_maps, split_doughs
    from pinsa.learning.fit_job import dataset_model

    path = _dataset(backend, world, data)
    dataset = load_dataset(path)
    default = dataset_model(dataset, str(path))
    pool, held = split_doughs(press_maps(dataset, default.dough), HELDOUT_FRACTION, 0)
    log = OUT / f"{backend}_{world}.jsonl"
    OUT.mkdir(parents=True, exist_ok=True)
    rows = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    done = {(r["doughs_asked"], r["per_dough"], r["replicate"]) for r in rows}
    for d, p, r in _runs():
        if (d, p, r) in done:
            continue
        group = pool if d == 0 else pool[r * d : (r + 1) * d]
        if d and (len(group) < d or r * d >= len(pool)):
            continue
        train = [g.head(p) if g.n_presses > p else g for g in group]
        t0 = time.perf_counter()
        fit = fit_physical(train, default, EVALUATIONS)
        cmp = compare_models(fit.model, default, held)
        row = {
            "backend": backend,
            "world": world,
            "doughs_asked": d,
            "per_dough": p,
            "replicate": r,
            "n_doughs": len(train),
            "n_presses": fit.n_train_presses,
            "values": fit.values,
            "comparison": cmp.as_json(),
            "wall_s": time.perf_counter() - t0,
        }
        rows.append(row)
        with log.open("a") as f:
            f.write(json.dumps(row) + "\n")
        sb = fit.values["dough.spring_back"]
        lo, hi = cmp.interval_m
        print(
            f"{backend}/{world} {len(train):>2} doughs x {p:>2}: {fit.n_train_presses:>3} presses, "
            f"spring_back {sb:.3f}, max_slope {fit.values['dough.max_slope']:.2f}, "
            f"held-out diff {cmp.mean_difference_m * 1e3:+.3f} mm "
            f"[{lo * 1e3:+.3f}, {hi * 1e3:+.3f}] {cmp.verdict} ({row['wall_s']:.0f} s)",
            flush=True,
        )
    return rows


#: The values the fit moves most (the others stay within a few % of the shipped ones).
SETTLE_KEYS = ("dough.spring_back", "dough.max_slope", "dough.axial_flow")
#: Settled: every replicate within this share of how far the whole-pool fit moved each value
#: from the shipped one, so a fit's direction and size are its data's, not one draw's scatter.
SETTLE_SHARE = 0.2


def settled(group: list[dict[str, Any]], ref: dict[str, float], start: dict[str, float]) -> bool:
    """Every fit of ``group`` within ``SETTLE_SHARE`` of the pool fit's move, each value."""
    return all(
        abs(r["values"][k] - ref[k]) <= SETTLE_SHARE * abs(ref[k] - start[k])
        for r in group
        for k in SETTLE_KEYS
    )


def table(rows: list[dict[str, Any]], truth: dict[str, float], start: dict[str, float]) -> str:
    """Per (doughs, presses per dough): the fitted values over the replicates, and settled."""
    full = [r for r in rows if r["doughs_asked"] == 0]
    if not full:
        return "no whole-pool fit yet: run again"
    ref = full[0]["values"]
    keys = (*SETTLE_KEYS, "hand.tilt_deg")
    lines = [
        "| doughs x presses | presses | fits | "
        + " | ".join(f"{k.split('.')[1]} mean (range)" for k in keys)
        + " | held-out diff mm, mean (verdicts) | settled |",
        "|---" * (len(keys) + 5) + "|",
    ]
    groups: dict[tuple[int, int], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["n_doughs"], r["per_dough"]), []).append(r)
    for (d, p), g in sorted(groups.items()):
        cells = []
        for k in keys:
            v = [r["values"][k] for r in g]
            cells.append(f"{statistics.mean(v):.3g} ({min(v):.3g}-{max(v):.3g})")
        diffs = [r["comparison"]["mean_difference_m"] * 1e3 for r in g]
        verdicts = ", ".join(sorted({r["comparison"]["verdict"] for r in g}))
        presses = statistics.mean(r["n_presses"] for r in g)
        lines.append(
            f"| {d} x {p} | {presses:.0f} (min {min(r['n_presses'] for r in g)}) | {len(g)} | "
            + " | ".join(cells)
            + f" | {statistics.mean(diffs):+.3f} ({verdicts}) | "
            + ("yes" if len(g) > 1 and settled(g, ref, start) else "no" if len(g) > 1 else "-")
            + " |"
        )
    named = ", ".join
    lines.append(
        "truth (each dough draws its own where the world says so: their mean): "
        + named(f"{k.split('.')[1]} {truth[k]:.3g}" for k in keys)
        + "; shipped (the fit's start): "
        + named(f"{k.split('.')[1]} {start[k]:.3g}" for k in keys)
        + "; whole-pool fit: "
        + named(f"{k.split('.')[1]} {ref[k]:.3g}" for k in keys)
    )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="station", choices=("station", "model"))
    parser.add_argument("--world", default="default", help="a simulated world (pinsa worlds)")
    parser.add_argument("--data", type=Path, default=None, help="a dataset instead of collecting")
    args = parser.parse_args()
    from pinsa.dough.model import PhysicalModel
    from pinsa.dough.world import world_variant
    from pinsa.learning.fit import model_values

    rows = measure(args.backend, args.world, args.data)
    truth = model_values(PhysicalModel())
    world = world_variant(args.world).config
    for key, drawn in (
        ("dough.spring_back", world.spring_back_range),
        ("dough.max_slope", world.max_slope_range),
        ("dough.axial_flow", world.axial_flow_range),
    ):
        if drawn:  # each dough draws its own: the doughs' mean is what a fit can find
            truth[key] = sum(drawn) / 2
    print(table(rows, truth, model_values(PhysicalModel())))


if __name__ == "__main__":
    main()
