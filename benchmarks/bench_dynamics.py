"""Dough models judged on worlds they were not built from (issue 12).

For every world variant (``pinsa worlds``): collect a press dataset on the simulated station
in that world (``pinsa collect --world W``, camera and segmentation included), split it by
dough (``split_doughs``, seed 0: a quarter of the doughs held out), then measure on the
held-out doughs only:

- the after-press map error, one press and k = 1..5 presses ahead without a scan, of the
  default model (the shipped physics), the fitted one (``pinsa fit``: Powell on the training
  presses) and the learned one (``pinsa fit --kind learned``: a network's correction over the
  fitted physics; and the same network without the physics);
- the learning curve of the fit: its errors after 25, 100, 400 and all training presses;
- what each model does to twin-search's presses and time, and the online refit
  (``twin-search-online``), against Greedy, on the same seeds.

The default world's default model is the simulator's own physics: its error there is the
measurement's (camera noise, the segmentation's 3 mm cut at the rim, the height map's
binning), the floor every model shares.

Run: ``python benchmarks/bench_dynamics.py`` (or ``make bench``); ~30 min on 2 cores. Datasets
and models are kept in ``out/bench_dynamics/`` and reused.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import out_dir, station_with

# isort: split
import statistics
import time
from pathlib import Path
from typing import Any

OUT = out_dir("bench_dynamics")
PRESSES = 640
COLLECT_SEED = 11  # doughs disjoint from the episodes' seeds 0..
CURVE = (25, 100, 400)
EVALUATIONS = 60
EPISODE_SEEDS = 6
LEARN_EPOCHS = 12
K_MAX = 5


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{v * 1000:.2f}"


def _world_models(world: str) -> dict[str, Any]:
    """Collect, fit and train in one world; the held-out errors of every model."""
    from pinsa.learning.collect import CollectJob, parts_dir_for, run_collect
    from pinsa.learning.dataset import load_dataset
    from pinsa.learning.fit import (
        first_presses,
        fit_physical,
        k_step_curve,
        press_maps,
        split_doughs,
    )
    from pinsa.learning.fit_job import dataset_model
    from pinsa.learning.model_file import physical_model_toml

    OUT.mkdir(parents=True, exist_ok=True)
    data = OUT / f"{world}.h5"
    t0 = time.perf_counter()
    if not data.exists():  # a finished dataset is kept (it records the station it came from)
        run_collect(
            CollectJob(
                out_path=data,
                presses=PRESSES,
                seed=COLLECT_SEED,
                world=world,
                resume=parts_dir_for(data).exists(),
            )
        )
    collect_s = time.perf_counter() - t0
    dataset = load_dataset(data)
    default = dataset_model(dataset, str(data))
    train, held = split_doughs(press_maps(dataset, default.dough), 0.25, 0)
    n_train = sum(d.n_presses for d in train)
    out: dict[str, Any] = {
        "world": world,
        "n_train": n_train,
        "n_held": sum(d.n_presses for d in held),
        "n_doughs": (len(train), len(held)),
        "collect_s": collect_s,
        "curves": {"default": k_step_curve(default, held, K_MAX)},
        "learning": [],
    }
    t0 = time.perf_counter()
    fitted = None
    for n in [s for s in CURVE if s < n_train] + [n_train]:
        fit = fit_physical(first_presses(train, n), default, EVALUATIONS)
        curve = k_step_curve(fit.model, held, 3)
        out["learning"].append((n, curve[0], curve[2]))
        fitted = fit
    assert fitted is not None
    out["fit_s"] = time.perf_counter() - t0
    out["values"] = fitted.values
    out["curves"]["fitted"] = k_step_curve(fitted.model, held, K_MAX)
    model_path = OUT / f"{world}_fitted.toml"
    model_path.write_text(physical_model_toml(fitted.model, {"label": "fitted"}))
    out["fitted_path"] = str(model_path)
    try:
        from pinsa.learning.dynamics import train_learned
    except ImportError:
        return out
    t0 = time.perf_counter()
    learned = train_learned(train, fitted.model, seed=0, epochs=LEARN_EPOCHS)
    out["learn_s"] = time.perf_counter() - t0
    out["curves"]["learned"] = k_step_curve(learned, held, K_MAX)
    learned_path = OUT / f"{world}_learned.pt"
    learned.save(learned_path, {"world": world})
    out["learned_path"] = str(learned_path)
    plain = train_learned(train, fitted.model, residual=False, seed=0, epochs=LEARN_EPOCHS)
    out["curves"]["learned, no physics"] = k_step_curve(plain, held, K_MAX)
    return out


def _episode(task: tuple[str, str, str | None, int]) -> tuple[str, str, int, int, float, str]:
    from pinsa.config import with_options
    from pinsa.run import simulate_episode

    world, strategy, model, seed = task
    # the fast renderer: the same frames as MuJoCo's to within 4 um (bench_fastcam), 2.5x faster
    config = with_options(station_with(camera={"renderer": "fast"}), world, model)
    ep = simulate_episode(config, strategy, seed).episode
    label = strategy if model is None else f"{strategy} ({Path(model).stem.split('_')[-1]})"
    return world, label, seed, ep.presses, ep.duration_s, ep.outcome


def run(workers: int | None = None) -> str:
    from pinsa.bench.executor import make_executor
    from pinsa.dough.world import HEIGHTFIELD_WORLDS as WORLDS  # mpm: issue 25's item 3

    t0 = time.perf_counter()
    worlds = list(WORLDS)
    results = {r["world"]: r for r in make_executor(workers).imap_unordered(_world_models, worlds)}
    tasks: list[tuple[str, str, str | None, int]] = []
    for w in worlds:
        r = results[w]
        for seed in range(EPISODE_SEEDS):
            tasks += [
                (w, "greedy", None, seed),
                (w, "twin-search", None, seed),
                (w, "twin-search", r["fitted_path"], seed),
                (w, "twin-search-online", None, seed),
            ]
            if "learned_path" in r:
                tasks.append((w, "twin-search", r["learned_path"], seed))
    eps: dict[tuple[str, str], dict[int, tuple[int, float, str]]] = {}
    for w, label, seed, n, t, outcome in make_executor(workers).imap_unordered(_episode, tasks):
        eps.setdefault((w, label), {})[seed] = (n, t, outcome)

    lines = [
        "## Dough models on worlds they were not built from (`bench_dynamics`)",
        "",
        f"Per world (`pinsa worlds`): {PRESSES} presses collected on the simulated station in "
        f"that world (`pinsa collect --world W --seed {COLLECT_SEED}`: camera, markers and "
        "segmentation, 70 % at the highest point, 30 % at random footprint points), split by "
        "dough (a quarter of the doughs held out, `--split-seed 0`). Errors are on the held-out "
        "doughs only: |model - measured| over the dough's footprint on the 2 mm model grid, "
        "pooled over presses. *k presses ahead*: the model presses k recorded presses one "
        "after the other from the scan before the first, with no scan between, and is compared "
        "with the scan after the last. `fitted`: the physics' values identified by Powell on "
        f"the training presses ({EVALUATIONS} evaluations); `learned`: the residual network "
        "over the fitted physics; `learned, no physics`: the same network predicting the map "
        "alone.",
        "",
        "The floor: in the default world the default model *is* the simulator's physics, so its "
        "error there (first rows) is the measurement's own (depth noise, the segmentation's "
        "3 mm cut at the rim, binning, the flank the camera cannot see), the error an exact "
        "model has. *Excess*: a model's 3-ahead error less that floor, as a share of the "
        "default model's excess in the same world.",
        "",
        "### After-press map error on held-out doughs, MAE [mm] (p95)",
        "",
        "| world | model | k = 1 | k = 2 | k = 3 | k = 4 | k = 5 | 3-ahead / default "
        "| excess 3-ahead / default's |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    held_target: list[str] = []
    floor3 = results["default"]["curves"]["default"][2]
    floor_mae = floor3.mae_m if floor3 is not None else 0.0
    for w in worlds:
        r = results[w]
        base3 = r["curves"]["default"][2]
        for name, curve in r["curves"].items():
            cells = ["-" if e is None else f"{_mm(e.mae_m)} ({_mm(e.p95_m)})" for e in curve]
            ratio = (
                f"{curve[2].mae_m / base3.mae_m:.2f}"
                if curve[2] is not None and base3 is not None
                else "-"
            )
            excess = "-"
            if curve[2] is not None and base3 is not None and base3.mae_m > floor_mae:
                excess = f"{(curve[2].mae_m - floor_mae) / (base3.mae_m - floor_mae):.2f}"
            lines.append(f"| {w} | {name} | " + " | ".join(cells) + f" | {ratio} | {excess} |")
        best = min(
            (c[2].mae_m for n, c in r["curves"].items() if n != "default" and c[2] is not None),
            default=None,
        )
        if best is not None and base3 is not None:
            ok = best <= 0.5 * base3.mae_m
            over = base3.mae_m - floor_mae
            excess = f"{(best - floor_mae) / over:.2f}" if over > 0 else "-"
            held_target.append(
                f"{w}: best 3-ahead {_mm(best)} mm vs default {_mm(base3.mae_m)} mm, ratio "
                f"{best / base3.mae_m:.2f}: {'holds' if ok else 'does not hold'} (excess over "
                f"the floor: {excess} of the default's)"
            )
    data = ", ".join(
        f"{w} {results[w]['n_train']} training / {results[w]['n_held']} held-out presses"
        for w in worlds
    )
    sizes_head = " | ".join(f"{n} presses" for n in (*CURVE, "all"))
    lines += [
        "",
        f"Data: {data}.",
        "",
        "Target, at most half the default model's 3-press-ahead error on every world:",
        "",
        *(f"- {t}" for t in held_target),
        "",
        "### Learning curve of the fit (held-out MAE [mm], one press / 3 ahead)",
        "",
        f"| world | {sizes_head} | 100 within 20 % of all |",
        "|---|" + "---|" * (len(CURVE) + 2),
    ]
    for w in worlds:
        r = results[w]
        cells = {
            n: f"{_mm(a.mae_m)} / {_mm(None if b is None else b.mae_m)}"
            for n, a, b in r["learning"]
        }
        sizes = [s for s in CURVE if s < r["n_train"]]
        row = [cells.get(s, "-") for s in CURVE] + [cells[r["n_train"]] + f" ({r['n_train']})"]
        at = {n: b for n, _, b in r["learning"]}
        verdict = "-"
        if 100 in sizes and at.get(100) is not None and at[r["n_train"]] is not None:
            rel = at[100].mae_m / at[r["n_train"]].mae_m - 1
            verdict = f"{'yes' if rel <= 0.2 else 'no'} ({rel:+.0%}, 3 ahead)"
        lines.append(f"| {w} | " + " | ".join(row) + f" | {verdict} |")
    lines += ["", "Fitted values (all training presses):", ""]
    for w in worlds:
        vals = ", ".join(f"{k.split('.')[1]} {v:.3g}" for k, v in results[w]["values"].items())
        lines.append(f"- {w}: {vals}")
    lines += [
        "",
        f"### What the model does to the planner (seeds 0-{EPISODE_SEEDS - 1}, timing `paper`)",
        "",
        "| world | strategy (model) | N_a mean | T mean [s] | N_a / greedy (median per seed) "
        "| T / greedy (median per seed) | flat |",
        "|---|---|---|---|---|---|---|",
    ]
    for w in worlds:
        greedy = eps[(w, "greedy")]
        for (ww, label), runs in eps.items():
            if ww != w:
                continue
            seeds = sorted(runs)
            na = statistics.median(runs[s][0] / greedy[s][0] for s in seeds)
            tt = statistics.median(runs[s][1] / greedy[s][1] for s in seeds)
            flat = sum(runs[s][2] == "flat" for s in seeds)
            lines.append(
                f"| {w} | {label} | {statistics.mean(runs[s][0] for s in seeds):.1f} | "
                f"{statistics.mean(runs[s][1] for s in seeds):.0f} | {na:.2f} | {tt:.2f} | "
                f"{flat}/{len(seeds)} |"
            )

    def collected(r: dict[str, Any]) -> str:
        if r["collect_s"] < 1.0:
            return "dataset reused from out/bench_dynamics"
        return f"collect {r['collect_s']:.0f} s"

    timing = ", ".join(
        f"{w}: {collected(results[w])}, fits {results[w]['fit_s']:.0f} s"
        + (f", learned {results[w]['learn_s']:.0f} s" if "learn_s" in results[w] else "")
        for w in worlds
    )
    lines += ["", f"Wall time {time.perf_counter() - t0:.0f} s ({timing}).", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
