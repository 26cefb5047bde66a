"""The 3D MLS-MPM dough world: seconds per press, Taichi's first compile, and Greedy on it.

Per press: the median wall time of ground-truth Greedy's presses (the highest cell, yaw along
the principal axis) on one CPU thread, and over them the paper's Fig. 3 correlations. Cold and
warm: a new process making a dough and pressing it once, with an empty Taichi offline cache (it
compiles the kernels) and again with the cache that run left (it loads them). Greedy:
``pinsa run --world mpm --strategy greedy`` on each seed (the simulated station, timing
``paper``): presses, the true final height, wall time.

Run: ``python benchmarks/bench_mpm.py [SEEDS]`` (needs ``pip install 'pinsa[mpm]'``).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import machine

# isort: split
import os
import statistics
import subprocess
import sys
import tempfile
import time

_FIRST_PRESS = """
import time, numpy as np
t = time.perf_counter()
from pinsa.dough.mpm import MpmConfig, MpmDough
from pinsa.dough.params import DoughParams
d = MpmDough.random(MpmConfig(), DoughParams(), np.random.default_rng(0))
d.press(d.highest_xy_m(), 0.0)
print(time.perf_counter() - t)
"""


def first_press_s(cache: str) -> float:
    """Seconds a new process takes to make an mpm dough and press it once, cache at ``cache``."""
    env = {**os.environ, "TI_OFFLINE_CACHE_FILE_PATH": cache, "PINSA_MPM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_PRESS], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def greedy_presses(presses: int = 24, seed: int = 0) -> tuple[list[float], float, float]:
    """Ground-truth Greedy's first ``presses`` presses on one dough (flat or not).

    Returns:
        (wall time of each press, and the correlations of the paper's Fig. 3 over them: the
        affected area and the mean drop, each against the height at the press point).
    """
    import numpy as np

    from pinsa.dough.calibration import press_effect_metrics
    from pinsa.dough.heightfield import press_yaw_rad
    from pinsa.dough.mpm import MpmConfig, MpmDough
    from pinsa.dough.params import DoughParams

    d = MpmDough.random(MpmConfig(), DoughParams(), np.random.default_rng(seed))
    times, z0, area, drop = [], [], [], []
    for _ in range(presses):
        xy = d.highest_xy_m()
        yaw = press_yaw_rad(d, xy)
        before = d.h_m.copy()
        t = time.perf_counter()
        effect = d.press(xy, yaw)
        times.append(time.perf_counter() - t)
        a, dz = press_effect_metrics(before, d.h_m, d.cell_m)
        z0.append(effect.initial_height_m)
        area.append(a)
        drop.append(dz)
    r_area = float(np.corrcoef(z0, area)[0, 1])
    r_drop = float(np.corrcoef(z0, drop)[0, 1])
    return times, r_area, r_drop


def greedy(seed: int) -> tuple[int, float, bool, float]:
    """``pinsa run --world mpm --strategy greedy --seed SEED``: presses, true H, flat, wall s."""
    from pinsa.config import load_station, with_options
    from pinsa.run import simulate_episode

    t = time.perf_counter()
    sim = simulate_episode(with_options(load_station(None), "mpm"), "greedy", seed)
    return sim.episode.presses, sim.true_final_height_m, sim.true_flat, time.perf_counter() - t


def run(seeds: int = 1, presses: int = 24) -> str:
    """Measure and return the Markdown section."""
    with tempfile.TemporaryDirectory() as cache:
        cold = first_press_s(cache)
        warm = first_press_s(cache)
    times, r_area, r_drop = greedy_presses(presses)
    lines = [
        "## The 3D MPM dough world (`bench_mpm`)",
        "",
        f"{machine()}; one Taichi thread. A press (MpmConfig defaults, "
        f"{len(times)} Greedy presses): median {statistics.median(times):.2f} s, "
        f"min {min(times):.2f} s, max {max(times):.2f} s. A new process's first dough and "
        f"press: {cold:.1f} s with an empty Taichi cache (compiling), {warm:.1f} s with it. "
        f"Over those presses (seed 0), the affected area and the mean drop correlate with the "
        f"height at the press point with r = {r_area:.2f} and {r_drop:.2f} (paper Fig. 3: 0.73 "
        "and 0.58; Greedy's presses only, a narrow range of heights).",
        "",
        "| seed | Greedy presses | true final H [mm] | truly flat | wall [s] | s / press |",
        "|---|---|---|---|---|---|",
    ]
    for seed in range(seeds):
        n, h, flat, wall = greedy(seed)
        lines.append(
            f"| {seed} | {n} | {h * 1000:.1f} | {'yes' if flat else 'no'} | {wall:.0f} "
            f"| {wall / max(n, 1):.2f} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run(int(sys.argv[1]) if len(sys.argv) > 1 else 1))
