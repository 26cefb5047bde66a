"""Dough physics benchmark: press speed, ground-truth Greedy presses, and the Fig. 3 trend.

Run: ``python benchmarks/bench_dough.py`` (about a minute on one core).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import machine

# isort: split
import statistics
import time

import numpy as np

from pinsa.dough.calibration import greedy_flatten, sample_press_effects
from pinsa.dough.heightfield import Dough, DoughParams, press_yaw_rad

SPEED_SEEDS = range(5)
SPEED_REPEATS = 7
GREEDY_SEEDS = range(30)
FIG3_DOUGHS = 40
FIG3_PRESSES = 20


def press_speed(params: DoughParams, reference: bool = False) -> tuple[float, float, int]:
    """Presses per second replaying recorded Greedy episodes (press calls only).

    ``reference``: the NumPy press instead of the compiled one (``bench_press`` compares
    them at length).

    Returns:
        (median presses/s over repeats, min over repeats, presses per repeat).
    """
    episodes = []
    for seed in SPEED_SEEDS:
        dough = Dough.random(params, np.random.default_rng(seed))
        probe = dough.copy()
        presses = []
        while probe.height_m() > 0.025 and len(presses) < 200:
            xy = probe.highest_xy_m()
            yaw = press_yaw_rad(probe, xy)
            presses.append((xy, yaw))
            probe.press(xy, yaw)
        episodes.append((dough, presses))
    n = sum(len(p) for _, p in episodes)
    rates = []
    for _ in range(SPEED_REPEATS):
        copies = [(d.copy(), p) for d, p in episodes]
        t0 = time.perf_counter()
        for d, presses in copies:
            for xy, yaw in presses:
                d.press(xy, yaw, reference=reference)
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates), min(rates), n


def greedy_counts(params: DoughParams) -> tuple[list[int], list[float], list[float]]:
    """Ground-truth Greedy presses to H <= 2.5 cm, final footprint area and aspect, per seed."""
    counts, areas, aspects = [], [], []
    for seed in GREEDY_SEEDS:
        dough = Dough.random(params, np.random.default_rng(1000 + seed))
        effects = greedy_flatten(dough, 0.025, 200)
        counts.append(len(effects) if dough.height_m() <= 0.025 else -1)
        i, j = np.nonzero(dough.h_m > 0.0005)
        areas.append(i.size * params.cell_m**2)
        ev = np.linalg.eigvalsh(np.cov(np.vstack([dough.x_m[j], dough.y_m[i]])))
        aspects.append(float(np.sqrt(ev[1] / ev[0])))
    return counts, areas, aspects


def run() -> str:
    """Measure and return the Markdown section."""
    params = DoughParams()
    rate_med, rate_min, n = press_speed(params)
    ref_med, ref_min, _ = press_speed(params, reference=True)
    counts, areas, aspects = greedy_counts(params)
    ok = [c for c in counts if c >= 0]
    z, area, drop = sample_press_effects(
        params, np.random.default_rng(7), FIG3_DOUGHS, FIG3_PRESSES
    )
    r_area = float(np.corrcoef(z, area)[0, 1])
    r_drop = float(np.corrcoef(z, drop)[0, 1])
    lines = [
        "## Dough physics (`pinsa.dough`)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_dough.py`.",
        "",
        "| figure | value | paper |",
        "|---|---|---|",
        f"| press speed, one core (median of {SPEED_REPEATS} repeats of {n} Greedy presses; "
        f"slowest repeat): compiled, NumPy reference | {rate_med:.0f} presses/s ({rate_min:.0f})"
        f", {ref_med:.0f} ({ref_min:.0f}) | - |",
        f"| ground-truth Greedy presses to H <= 2.5 cm, {len(counts)} seeds: mean +- std "
        f"[min, max] | {statistics.mean(ok):.1f} +- {statistics.stdev(ok):.1f} "
        f"[{min(ok)}, {max(ok)}]; not flat in 200: {len(counts) - len(ok)} | 30 |",
        f"| final footprint area, mean [min, max] | {statistics.mean(areas) * 1e4:.0f} cm^2 "
        f"[{min(areas) * 1e4:.0f}, {max(areas) * 1e4:.0f}] | - |",
        f"| final footprint aspect (PCA std ratio), mean [min, max] | "
        f"{statistics.mean(aspects):.2f} [{min(aspects):.2f}, {max(aspects):.2f}] | oblong |",
        f"| Fig. 3: r(initial height, affected area), {z.size} presses | {r_area:.2f} | 0.73 |",
        f"| Fig. 3: r(initial height, mean drop) | {r_drop:.2f} | 0.58 |",
        "",
        f"Fig. 3 presses: {FIG3_DOUGHS} random doughs, up to {FIG3_PRESSES} presses each, half at "
        "the highest point and half at a random dough cell, yaw along the principal axis; "
        "affected cells dropped >= 1.5 mm and hold >= 0.5 mm of dough before and after "
        "(paper sec. 4), on the 2 mm simulation grid rather than the paper's 5 mm bins.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
