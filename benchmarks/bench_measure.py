"""measure() and bin_heights(): the compiled kernels against their numpy references, side by side.

- **Per call**: ``measure`` and ``bin_heights`` (the model env's 64 x 64 map) on the model
  station's clouds (the true field of ``MODEL_SEEDS`` fresh doughs and of the same doughs
  pressed, measured as ``pinsa.perception.field`` does, without H's standard error) and on
  synthetic camera clouds (``pinsa.testing.clouds``, segmented, measured as
  ``CameraPerception`` does, with the standard error; with their viewpoint, which runs the
  hidden-flank completion, and without). Reference and compiled calls alternate on each cloud,
  ``REPEATS`` times each; median and 90th percentile over all calls of a kind. Each state and
  map is checked to be bit for bit the reference's.
- **Model env**: steps per second of ``pinsa/DoughFlattenModel-v0`` under ``GreedyPolicy``,
  seeds 0-4, pinned to one core, with the compiled kernels and inside ``reference_kernels()``
  (the numpy path: what the env ran before), alternating, median of ``ENV_REPEATS`` runs.
- **First call in a fresh process**: the import of ``pinsa.perception.measure`` and the first
  ``measure`` and ``bin_heights`` calls, with an empty ``NUMBA_CACHE_DIR`` (cold: the kernels
  are compiled), then with the cache that run left (warm: loaded from disk), and on the
  reference (``PINSA_REFERENCE_KERNELS=1``, numba never imported).

One BLAS thread. Run: ``python benchmarks/bench_measure.py`` (about a minute).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import first_calls as first_calls_of
from common import one_core

# isort: split
import dataclasses
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pinsa.config import PerceptionConfig, StationConfig
from pinsa.dough import Dough
from pinsa.dough.grid import bin_heights, bin_heights_reference, reference_kernels
from pinsa.perception.measure import measure, measure_reference
from pinsa.perception.segment import segment_dough
from pinsa.sim.model import field_cloud
from pinsa.testing.clouds import default_view, dome_heights, render_cloud, view_from
from pinsa.types import DoughCloud

MODEL_SEEDS = range(8)
PRESSES = 6  # each model dough is measured fresh and after this many presses
CAMERA_SEEDS = range(4)
REPEATS = 40
ENV_SEEDS = range(5)
ENV_REPEATS = 5
#: The model env's map: 64 cells over the press workspace (``pinsa.gym.PressMapping``).
MAP = ((0.0, 0.0), 64, 0.38 / 64)


def model_clouds() -> list[DoughCloud]:
    """The true field of fresh model doughs and of the same doughs pressed at their top."""
    cfg = StationConfig()
    out = []
    for seed in MODEL_SEEDS:
        rng = np.random.default_rng(seed)
        dough = Dough.random(cfg.dough, rng, cfg.hand)
        out.append(field_cloud(dough, cfg.perception.above_plane_m))
        for _ in range(PRESSES):
            state = measure(field_cloud(dough, cfg.perception.above_plane_m), standard_error=False)
            dough.press(state.highest_xy_m, float(np.arctan2(state.axis_xy[1], state.axis_xy[0])))
        out.append(field_cloud(dough, cfg.perception.above_plane_m))
    return out


def camera_clouds() -> list[DoughCloud]:
    """Segmented synthetic camera clouds: the station's view and two others, lumpy domes."""
    T_default, K = default_view()
    views = [T_default, view_from(30.0, 0.9), view_from(55.0, 0.9, azimuth_deg=120.0)]
    x = y = np.arange(-0.2, 0.2001, 0.002)
    out = []
    for seed in CAMERA_SEEDS:
        rng = np.random.default_rng(seed)
        centre = (rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04))
        h = dome_heights(x, y, center_xy_m=centre, yaw_rad=rng.uniform(-1.5, 1.5), lumps=4, rng=rng)
        T = views[seed % len(views)]
        cloud = render_cloud(h, x, y, T, K, rng)
        out.append(segment_dough(cloud, T, PerceptionConfig(), np.random.default_rng(0)))
    return out


def _state(s: Any) -> bytes:
    floats = [s.height_m, *s.highest_xy_m, *s.centroid_xy_m, *s.axis_xy, s.height_se_m]
    return np.array(floats).tobytes() + bytes(str(s.n_points), "ascii")


def _time(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def per_call(clouds: list[DoughCloud], standard_error: bool) -> dict[str, list[float]]:
    """Seconds per call of both paths of measure and bin_heights, alternating, on each cloud."""
    times: dict[str, list[float]] = {k: [] for k in ("m_ref", "m_fast", "b_ref", "b_fast")}
    centre, n, cell_m = MAP
    for cloud in clouds:
        pts = cloud.points_m
        fast, ref = (
            measure(cloud, standard_error=standard_error),
            measure_reference(cloud, standard_error=standard_error),
        )
        assert _state(fast) == _state(ref), "measure differs from its reference"
        fast_map = bin_heights(pts, centre, n, cell_m)
        ref_map = bin_heights_reference(pts, centre, n, cell_m)
        assert fast_map.tobytes() == ref_map.tobytes(), "bin_heights differs from its reference"
        for _ in range(REPEATS):
            times["m_ref"].append(
                _time(lambda c=cloud: measure_reference(c, standard_error=standard_error))
            )
            times["m_fast"].append(_time(lambda c=cloud: measure(c, standard_error=standard_error)))
            times["b_ref"].append(_time(lambda p=pts: bin_heights_reference(p, centre, n, cell_m)))
            times["b_fast"].append(_time(lambda p=pts: bin_heights(p, centre, n, cell_m)))
    return times


def _us(t: list[float]) -> str:
    return f"{1e6 * statistics.median(t):,.0f} / {1e6 * float(np.percentile(t, 90)):,.0f}"


def _speedup(ref: list[float], fast: list[float]) -> str:
    return f"{statistics.median(ref) / statistics.median(fast):.1f}x"


def env_steps_per_s() -> tuple[list[float], list[float], int, str]:
    """Model env steps/s, compiled and reference, alternating; and the steps a run."""
    import gymnasium

    import pinsa.gym as pg

    fast: list[float] = []
    ref: list[float] = []
    steps = 0
    with one_core() as pinned:
        env = gymnasium.make(pg.MODEL_ENV_ID)
        policy = pg.GreedyPolicy(env.unwrapped.mapping)

        def run() -> float:
            nonlocal steps
            steps, step_s = 0, 0.0
            for seed in ENV_SEEDS:
                obs, info = env.reset(seed=seed)
                while True:
                    t0 = time.perf_counter()
                    obs, _, terminated, truncated, info = env.step(policy(obs, info))
                    step_s += time.perf_counter() - t0
                    steps += 1
                    if terminated or truncated:
                        break
            return steps / step_s

        run()  # compile or load the kernels, warm the caches
        for _ in range(ENV_REPEATS):
            fast.append(run())
            with reference_kernels():
                ref.append(run())
        env.close()
    return fast, ref, steps, pinned


_FIRST_CALL = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from pinsa.dough.grid import bin_heights
from pinsa.perception.measure import measure
from pinsa.types import DoughCloud, Plane
t1 = time.perf_counter()
data = np.load(sys.argv[1])
cloud = DoughCloud(data["points"], Plane((0.0, 0.0, 1.0), 0.0), 1, tuple(data["viewpoint"]))
t2 = time.perf_counter()
measure(cloud)
t3 = time.perf_counter()
bin_heights(cloud.points_m, (0.0, 0.0), 64, 0.38 / 64)
t4 = time.perf_counter()
measure(cloud)
bin_heights(cloud.points_m, (0.0, 0.0), 64, 0.38 / 64)
t5 = time.perf_counter()
print(json.dumps([t1 - t0, t3 - t2, t4 - t3, t5 - t4, "numba" in sys.modules]))
"""


def first_calls(cloud: DoughCloud) -> list[tuple[str, list[Any]]]:
    """Import and first-call times in fresh processes: cold cache, warm cache, reference."""
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "cloud.npz"
        np.savez(data, points=cloud.points_m, viewpoint=np.asarray(cloud.viewpoint_m))
        return first_calls_of(_FIRST_CALL, data)


def run() -> str:
    """Measure and return the Markdown section."""
    model = model_clouds()
    camera = camera_clouds()
    kinds = [
        (f"model field, {len(model)} clouds, no SE", model, False),
        (f"camera + viewpoint, {len(camera)} clouds, SE", camera, True),
        (
            f"camera, no viewpoint, {len(camera)} clouds, SE",
            [dataclasses.replace(c, viewpoint_m=None) for c in camera],
            True,
        ),
    ]
    rows = []
    for name, clouds, se in kinds:
        t = per_call(clouds, se)
        n_pts = int(statistics.median(c.points_m.shape[0] for c in clouds))
        rows.append(
            f"| {name} | {n_pts:,} | {_us(t['m_ref'])} | {_us(t['m_fast'])} | "
            f"{_speedup(t['m_ref'], t['m_fast'])} | {_us(t['b_ref'])} | {_us(t['b_fast'])} | "
            f"{_speedup(t['b_ref'], t['b_fast'])} |"
        )
    fast, ref, steps, pinned = env_steps_per_s()
    starts = first_calls(camera[0])
    lines = [
        "## measure() and bin_heights(): compiled kernels against the numpy reference "
        "(`bench_measure`)",
        "",
        f"Per call, µs, median / 90th percentile over {REPEATS} calls per cloud, reference and "
        "compiled alternating; every state and map checked bit for bit against the reference's. "
        "`bin_heights` is the model env's 64 x 64 map of the same cloud. SE: H's standard error "
        "(the model station measures without it).",
        "",
        "| clouds | points (median) | measure, reference | measure, compiled | speed-up "
        "| bin_heights, reference | bin_heights, compiled | speed-up |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"`pinsa/DoughFlattenModel-v0`, `GreedyPolicy`, seeds {ENV_SEEDS.start}-"
        f"{ENV_SEEDS.stop - 1} ({steps} steps a run), {pinned}, median [min, max] of "
        f"{ENV_REPEATS} runs, alternating; steps over the time in `step`:",
        "",
        "| kernels | steps/s | ms per step |",
        "|---|---|---|",
        f"| compiled | {statistics.median(fast):,.0f} [{min(fast):,.0f}, {max(fast):,.0f}] | "
        f"{1e3 / statistics.median(fast):.2f} |",
        f"| reference (`reference_kernels()`) | {statistics.median(ref):,.0f} "
        f"[{min(ref):,.0f}, {max(ref):,.0f}] | {1e3 / statistics.median(ref):.2f} |",
        "",
        "First calls in a fresh process, s (the camera cloud with its viewpoint; measure with "
        "its SE, so every measure kernel runs):",
        "",
        "| process | import | first measure | first bin_heights | both again | numba imported |",
        "|---|---|---|---|---|---|",
        *(
            f"| {name} | {imp:.2f} | {m:.3f} | {b:.3f} | {again:.4f} | {'yes' if nb else 'no'} |"
            for name, (imp, m, b, again, nb) in starts
        ),
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
