"""Calibrate the simulated world to part of the paper (issue 12, section 5); check the rest.

Fit (``pinsa.bench.paper_fit.fit_world``, on the dough model alone, calibration seeds 100-119):
the dough material, the hand's tilt and the Human-like areas, to Greedy N_a = 30, Human-like
N_a = 40 and Fig. 3's r = 0.73 / 0.58. Check (the simulated station with its camera, seeds
0-19, the benchmark's doughs, never seen by the fit): the paper's four strategies in the default
world and in the calibrated one, each with an NN-Greedy predictor trained on its own world
(``ensure_predictor``: 1000 station presses from collection seed 1000, as ``pinsa bench``
makes one). The held-out figures are every Table 1 figure the fit did not use.

"Better", fixed before the check was run: a lower mean absolute relative error (MARE) over
the ten held-out figures, |ours - paper| / paper averaged with equal weights.

Run: ``python benchmarks/bench_paper.py [--reuse]`` (or ``make bench``); ``--reuse`` keeps the
fit and the station rows of a previous run in ``out/paper_fit/`` (the predictors are always
reused when their folder has one). Measured on the shared 2-core machine (load ~6): fit
16 min, the two predictors 10 min (in parallel, the first time), station check 10 min.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import out_dir, station_file

# isort: split
import argparse
import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

OUT = out_dir("paper_fit")
STRATEGIES = ("greedy", "nn-greedy", "human-like", "greedy-random")
CHECK_SEEDS = range(20)
WORKERS = 2
#: bench_dough's Fig. 3 sample (default_rng(7), 40 doughs x 20 presses): r on presses the fit
#: never saw.
FIG3_CHECK = (7, 40, 20)


def _paper() -> dict[str, float]:
    from pinsa.bench.table1 import PAPER_TABLE1

    out: dict[str, float] = {}
    for s, (n, t, f) in PAPER_TABLE1.items():
        out[f"{s} N_a"], out[f"{s} T"], out[f"{s} N_a/s"] = float(n), t, f
    return out


#: The figures the fit used, and those it never saw (the check's).
FITTED = ("greedy N_a", "human-like N_a", "r_area", "r_depth")
HELD_OUT = (
    "nn-greedy N_a",
    "nn-greedy T",
    "greedy-random N_a",
    "greedy-random T",
    "greedy T",
    "human-like T",
    "greedy N_a/s",
    "nn-greedy N_a/s",
    "human-like N_a/s",
    "greedy-random N_a/s",
)


def _station_figures(rows: list[Any]) -> dict[str, float]:
    """Table 1's figures as ``pinsa bench`` computes them: means over the episodes."""
    out: dict[str, float] = {}
    for s in STRATEGIES:
        mine = [r for r in rows if r.strategy == s]
        out[f"{s} N_a"] = float(np.mean([r.presses for r in mine]))
        out[f"{s} T"] = float(np.mean([r.duration_s for r in mine]))
        out[f"{s} N_a/s"] = float(np.mean([r.presses_per_s for r in mine]))
        out[f"{s} scans"] = float(np.mean([r.scans for r in mine]))
        out[f"{s} flat"] = float(sum(r.outcome == "flat" for r in mine))
    return out


def _fig3(world: Any) -> tuple[float, float, int]:
    from pinsa.bench.paper_fit import press_effects

    seed, doughs, presses = FIG3_CHECK
    z, a, d = press_effects(
        world.dough, np.random.default_rng(seed), doughs, presses, hand=world.hand
    )
    return float(np.corrcoef(z, a)[0, 1]), float(np.corrcoef(z, d)[0, 1]), int(z.size)


def _mare(fig: dict[str, float], paper: dict[str, float], keys: tuple[str, ...]) -> float:
    return float(np.mean([abs(fig[k] - paper[k]) / paper[k] for k in keys]))


def _row_to_json(r: Any) -> dict[str, Any]:
    return dataclasses.asdict(r)


def _rows_from_json(items: list[dict[str, Any]]) -> list[Any]:
    from pinsa.bench.table1 import EpisodeRow

    return [EpisodeRow(**d) for d in items]


def _fit(reuse: bool) -> tuple[Any, dict[str, Any]]:
    """The fitted world and the fit's record (``out/paper_fit/fit.json``)."""
    from pinsa.bench.paper_fit import FREE_PARAMETERS, HumanLikeAreas, fit_world, world_at

    path = OUT / "fit.json"
    if reuse and path.exists():
        record = json.loads(path.read_text())
        world = world_at(record["best_unit"])
        assert world.human_like == HumanLikeAreas(**record["human_like"])
        return world, record

    def progress(ev: Any) -> None:
        f = ev.figures
        print(
            f"  fit {ev.phase:11s} loss {ev.loss:.4f}  G {f.greedy_presses:.1f} "
            f"HL {f.human_like_presses:.1f} r {f.r_area:.2f} {f.r_depth:.2f}",
            file=sys.stderr,
            flush=True,
        )

    result = fit_world(workers=WORKERS, on_evaluation=progress)
    best = min(result.evaluations, key=lambda e: e.loss)
    record = {
        "best_unit": list(best.unit),
        "loss": result.loss,
        "default_loss": result.default_loss,
        "wall_s": result.wall_s,
        "workers": result.workers,
        "n_evaluations": len(result.evaluations),
        "parameters": [dataclasses.asdict(p) for p in FREE_PARAMETERS],
        "human_like": dataclasses.asdict(result.world.human_like),
        "figures": {
            "default": _figs_json(result.default_figures),
            "calibrated": _figs_json(result.figures),
        },
        "evaluations": [
            {"phase": e.phase, "unit": list(e.unit), "loss": e.loss, **_figs_json(e.figures)}
            for e in result.evaluations
        ],
    }
    assert world_at(best.unit) == result.world
    OUT.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1))
    return result.world, record


def _figs_json(f: Any) -> dict[str, float]:
    return {
        "greedy_presses": f.greedy_presses,
        "human_like_presses": f.human_like_presses,
        "r_area": f.r_area,
        "r_depth": f.r_depth,
        "greedy_scans": f.mean("greedy", "scans"),
        "human_like_scans": f.mean("human-like", "scans"),
        "human_like_not_flat": f.not_flat("human-like"),
        "greedy_not_flat": f.not_flat("greedy"),
    }


def _station_file(world: Any) -> tuple[Path | None, str]:
    """The calibrated world's station file (the check's workers load it) and its key.

    The key names the world by its values that differ from the shipped ones (the folders of the
    predictor and the kept rows carry it, so a later run finds them); the file is the whole
    station.
    """
    from pinsa.config import load_station

    changed = world.station_toml()
    if not changed:
        return None, "default"
    key = hashlib.sha256(changed.encode()).hexdigest()[:10]
    config = load_station(None).replace(dough=world.dough, hand=world.hand)
    note = "the calibrated world (benchmarks/bench_paper.py)"
    return station_file(config, OUT, note, f"station_{key}.toml"), key


def _model_only(world: Any) -> dict[str, float]:
    """Model-only N_a and scans on the check seeds (what the fit sees, on the station's doughs)."""
    from pinsa.bench.paper_fit import model_episodes

    strategies = ("greedy", "human-like", "greedy-random")
    eps = model_episodes(world, strategies, CHECK_SEEDS, WORKERS)
    out: dict[str, float] = {}
    for s in strategies:
        out[f"{s} N_a"] = float(np.mean([e.presses for e in eps if e.strategy == s]))
        out[f"{s} scans"] = float(np.mean([e.scans for e in eps if e.strategy == s]))
    return out


def run(reuse: bool = False) -> str:
    from pinsa.bench.paper_fit import (
        FIT_TARGETS,
        FREE_PARAMETERS,
        STATION_OVER_MODEL,
        World,
        fit_linear_timing,
        prepare_predictors,
        run_station_check,
    )

    OUT.mkdir(parents=True, exist_ok=True)
    r_paper = {"r_area": FIT_TARGETS["r_area"], "r_depth": FIT_TARGETS["r_depth"]}
    paper = _paper() | r_paper | {f"fit {k}": v for k, v in r_paper.items()}
    t0 = time.perf_counter()
    world, record = _fit(reuse)
    fit_s = record["wall_s"]
    default = World()
    cal_path, cal_key = _station_file(world)

    t1 = time.perf_counter()
    predictors = prepare_predictors(
        [(OUT / "predictor_default", None), (OUT / f"predictor_{cal_key}", cal_path)], WORKERS
    )
    predictor_s = time.perf_counter() - t1

    t2 = time.perf_counter()
    rows: dict[str, list[Any]] = {}
    check_walls: dict[str, float] = {}
    for name, w, station, model in (
        ("default", default, None, predictors[0]),
        ("calibrated", world, cal_path, predictors[1]),
    ):
        cache = OUT / f"rows_{name}.json"
        if reuse and cache.exists() and json.loads(cache.read_text())["key"] == cal_key:
            cached = json.loads(cache.read_text())
            rows[name] = _rows_from_json(cached["rows"])
            check_walls[name] = float(cached.get("wall_s", float("nan")))
            continue
        t = time.perf_counter()
        rows[name] = run_station_check(
            STRATEGIES, CHECK_SEEDS, station, model, w.human_like, workers=WORKERS
        )
        check_walls[name] = time.perf_counter() - t
        cache.write_text(
            json.dumps(
                {
                    "key": cal_key,
                    "wall_s": check_walls[name],
                    "rows": [_row_to_json(r) for r in rows[name]],
                }
            )
        )
    check_s = time.perf_counter() - t2

    figs: dict[str, dict[str, float]] = {}
    model_only: dict[str, dict[str, float]] = {}
    for name, w in (("default", default), ("calibrated", world)):
        figs[name] = _station_figures(rows[name])
        ra, rd, _ = _fig3(w)
        figs[name] |= {"r_area": ra, "r_depth": rd}
        fit_figs = record["figures"][name]
        figs[name] |= {"fit r_area": fit_figs["r_area"], "fit r_depth": fit_figs["r_depth"]}
        model_only[name] = _model_only(w)
    timing = fit_linear_timing(rows["default"])

    def cell(key: str, name: str, fmt: str) -> str:
        return format(figs[name][key], fmt)

    def line(label: str, key: str, fmt: str, paper_fmt: str | None = None) -> str:
        p = format(paper[key], paper_fmt or fmt)
        return f"| {label} | {p} | {cell(key, 'default', fmt)} | {cell(key, 'calibrated', fmt)} |"

    mare = {n: _mare(figs[n], paper, HELD_OUT) for n in figs}
    mare_fit = {n: _mare(figs[n], paper, FITTED) for n in figs}
    better = mare["calibrated"] < mare["default"]
    fastest = {n: min(STRATEGIES, key=lambda s, n=n: figs[n][f"{s} T"]) for n in figs}
    ratios = ", ".join(f"{k} {v:.3f}" for k, v in STATION_OVER_MODEL.items())
    lines = [
        "## The world calibrated to part of the paper, checked on the rest (`bench_paper`)",
        "",
        "Fit on the dough model alone (`pinsa.bench.paper_fit`, no camera; calibration seeds "
        "100-119, Fig. 3 on its own generators): the dough material, the hand's tilt and the "
        "Human-like areas to Greedy N_a 30, Human-like N_a 40 and Fig. 3's r 0.73 / 0.58 "
        f"(model N_a scaled by the station/model ratios {ratios}). "
        f"{record['n_evaluations']} points (Sobol screen, then Nelder-Mead), "
        f"{fit_s:.0f} s on {record['workers']} processes; loss {record['default_loss']:.3f} "
        f"(defaults) -> {record['loss']:.3f}. Check on the simulated station (camera, timing "
        "`paper`), seeds 0-19, the benchmark's doughs; NN-Greedy with a predictor trained on "
        "its own world (1000 station presses from collection seed 1000, as `pinsa bench` "
        "makes one). Ours: means over 20 episodes (paper: one run each).",
        "",
        "Fitted on:",
        "",
        "| figure | paper | default world | calibrated world |",
        "|---|---|---|---|",
        line("Greedy N_a (station)", "greedy N_a", ".1f", ".0f"),
        line("Human-like N_a (station)", "human-like N_a", ".1f", ".0f"),
        line("Fig. 3 r(z_init, area), fit sample", "fit r_area", ".2f"),
        line("Fig. 3 r(z_init, mean drop), fit sample", "fit r_depth", ".2f"),
        line("Fig. 3 r(z_init, area), bench_dough's sample", "r_area", ".2f"),
        line("Fig. 3 r(z_init, mean drop), bench_dough's sample", "r_depth", ".2f"),
        "",
        "Held out (never in the objective):",
        "",
        "| figure | paper | default world | calibrated world |",
        "|---|---|---|---|",
        line("NN-Greedy N_a", "nn-greedy N_a", ".1f", ".0f"),
        line("NN-Greedy T [s]", "nn-greedy T", ".0f"),
        line("Greedy-random N_a", "greedy-random N_a", ".1f", ".0f"),
        line("Greedy-random T [s]", "greedy-random T", ".0f"),
        line("Greedy T [s]", "greedy T", ".0f"),
        line("Human-like T [s]", "human-like T", ".0f"),
        line("Greedy N_a/s [Hz]", "greedy N_a/s", ".4f"),
        line("NN-Greedy N_a/s [Hz]", "nn-greedy N_a/s", ".4f"),
        line("Human-like N_a/s [Hz]", "human-like N_a/s", ".4f"),
        line("Greedy-random N_a/s [Hz]", "greedy-random N_a/s", ".4f"),
        f"| **MARE, the ten held-out figures** | 0 | {mare['default']:.3f} "
        f"| {mare['calibrated']:.3f} |",
        f"| MARE, the fitted figures (station N_a, bench_dough's r) | 0 | "
        f"{mare_fit['default']:.3f} | {mare_fit['calibrated']:.3f} |",
        "",
        f"Verdict (better = lower held-out MARE, fixed before the check): the calibrated world "
        f"does {'better' if better else 'NOT do better'} on the held-out figures "
        f"({mare['default']:.3f} -> {mare['calibrated']:.3f}). Fastest strategy by mean T "
        f"(paper: Human-like): default {fastest['default']}, calibrated {fastest['calibrated']}. "
        f"Episodes ending flat (of 20): "
        + "; ".join(
            f"{n}: " + ", ".join(f"{s} {figs[n][f'{s} flat']:.0f}" for s in STRATEGIES)
            for n in figs
        )
        + ". Scans per episode: "
        + "; ".join(
            f"{n}: " + ", ".join(f"{s} {figs[n][f'{s} scans']:.1f}" for s in STRATEGIES)
            for n in figs
        )
        + ".",
        "",
        "Model-only runs on the same seeds 0-19 (the fit's proxy; station in brackets): "
        + "; ".join(
            f"{n}: "
            + ", ".join(
                f"{s} N_a {model_only[n][f'{s} N_a']:.1f} ({figs[n][f'{s} N_a']:.1f})"
                for s in ("greedy", "human-like", "greedy-random")
            )
            for n in model_only
        )
        + ". The paper profile's T, linear in presses and scans (default-world station: "
        + ", ".join(f"{s} {v:.2f} s/press" for s, v in timing.press_s.items())
        + f", {timing.scan_s:.2f} s/scan).",
        "",
        "Fitted values (box: the fit's bounds):",
        "",
        "| value | default | calibrated | box |",
        "|---|---|---|---|",
    ]
    for p in FREE_PARAMETERS:
        d = getattr(getattr(default, p.section), p.name)
        c = getattr(getattr(world, p.section), p.name)
        lines.append(f"| `{p.section}.{p.name}` | {d:.4g} | {c:.4g} | [{p.low:g}, {p.high:g}] |")
    lines += [
        f"| `human_like.spacing_m` (not fitted: the paper's 2 cm) | "
        f"{default.human_like.spacing_m:g} | {world.human_like.spacing_m:g} | - |",
        "",
        f"Station file of the calibrated world: `{cal_path}` (the shipped station with the "
        "calibrated `[dough]` and `[hand]`; the Human-like areas have no section and were set "
        "on `HumanLike` inside the check's workers). "
        f"Wall: fit {fit_s:.0f} s{' (reused)' if reuse else ''}, predictors {predictor_s:.0f} s, "
        f"station check {check_s:.0f} s ({2 * len(STRATEGIES) * len(CHECK_SEEDS)} episodes"
        + (f"; reused, run in {sum(check_walls.values()):.0f} s" if check_s < 60 else "")
        + "), "
        f"{time.perf_counter() - t0:.0f} s in all.",
    ]
    text = "\n".join(lines) + "\n"
    (OUT / "paper_fit.md").write_text(text)
    (OUT / "figures.json").write_text(
        json.dumps({"paper": paper, "figures": figs, "model_only": model_only}, indent=1)
    )
    return text


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reuse", action="store_true", help="keep the fit and rows in OUT")
    print(run(parser.parse_args().reuse))
