"""Learning benchmark: collection speed, analysis time per press, training time and test error.

- Collection: presses per second of ``run_collect`` on the simulated station (MuJoCo render,
  depth noise, marker calibration per dough, segmentation, the loop) and on the dough model
  alone (no camera), each the median of fresh collections on different seeds.
- Analysis: CPU time per press of the paper's section-4 maps (two Delaunay maps, 1 mm grid
  binned to 5 mm) and of the fast direct-binning path, one process, median of repeats.
- Fig. 3 and the predictor: ``run_analyze`` and ``run_train`` (defaults: the heat map with the
  twin, split by dough 70/10/20, the paper's plain MLP trained on the same split) on a station
  dataset of ``PINSA_BENCH_PRESSES`` presses (default 4000, seed 0, what ``pinsa collect
  --presses 4000 --seed 0`` makes; cached in ``out/bench/`` and reused through ``--resume``,
  which gives the same samples) and on 2000 presses from the dough model, where the clouds are
  the true height field. On the station data the heat map is also trained on two more split
  seeds (other test doughs) and without the twin, to give the spread and what the twin adds.
- Label noise: how far the highest point ``measure`` reports moves when the camera looks at the
  same dough again (``RESCANS`` frames at every scan of Greedy episodes): the mean distance
  between two frames, and of each frame's highest point to the geometric median of the others.

One thread for BLAS and OpenMP (``common``, imported before numpy).
Run: ``python benchmarks/bench_learning.py`` (about 25 minutes on the 2-core machine, plus
about 20 minutes the first time, to collect the station dataset).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import learning_dir, machine

# isort: split
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from pinsa.errors import InputError, PinsaError
from pinsa.learning.analysis import (
    PAPER_R_AREA,
    PAPER_R_DEPTH,
    AnalyzeJob,
    analyze_dataset,
    run_analyze,
)
from pinsa.learning.collect import CollectJob, parts_dir_for, run_collect
from pinsa.learning.dataset import load_dataset
from pinsa.learning.train import PAPER_TEST_ERROR_M, TrainJob, run_train

OUT = learning_dir()
STATION_PRESSES = int(os.environ.get("PINSA_BENCH_PRESSES", "4000"))
SPLIT_SEEDS = (0, 1, 2)
RESCAN_DOUGHS = (200, 201)
RESCANS = 6
MODEL_PRESSES = 2000
SPEED_SEEDS = (101, 102, 103)
SPEED_PRESSES = {"station": 60, "model": 200}
ANALYSIS_SAMPLES = 30
ANALYSIS_REPEATS = 3


def collection_speed(backend: str) -> tuple[float, float]:
    """Median and slowest presses/s over fresh collections on different seeds."""
    rates = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in SPEED_SEEDS:
            n = SPEED_PRESSES[backend]
            path = Path(tmp) / f"{backend}_{seed}.h5"
            t0 = time.perf_counter()
            run_collect(CollectJob(out_path=path, presses=n, seed=seed, backend=backend))
            rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates), min(rates)


def analysis_speed(path: Path) -> dict[str, float]:
    """Median CPU seconds per press of each height-map path, in this one process."""
    ds = load_dataset(path)
    idx = np.arange(min(ANALYSIS_SAMPLES, ds.n_samples))
    out = {}
    for method in ("delaunay", "bin"):
        times = [
            analyze_dataset(ds, method, idx).seconds_per_sample for _ in range(ANALYSIS_REPEATS)
        ]
        out[method] = statistics.median(times)
    return out


def _dataset(backend: str, presses: int, seed: int) -> tuple[Path, float]:
    """A cached dataset (collected once, then resumed = reused); the wall time spent now."""
    path = OUT / f"learning_{backend}_{presses}_seed{seed}.h5"
    job = CollectJob(out_path=path, presses=presses, seed=seed, backend=backend, resume=True)
    t0 = time.perf_counter()
    try:
        run_collect(job)
    except InputError:  # a cache from another station config: collect afresh
        path.unlink(missing_ok=True)
        shutil.rmtree(parts_dir_for(path), ignore_errors=True)
        t0 = time.perf_counter()
        run_collect(job)
    return path, time.perf_counter() - t0


def label_noise() -> dict[str, float]:
    """Rescan the dough at every scan of Greedy episodes; how far the reported highest point moves.

    Returns:
        ``pairwise_m``: mean distance between two rescans' highest points; ``floor_m``: mean
        distance of each rescan's highest point to the geometric median of the others; ``scans``.
    """
    from pinsa.config import StationConfig
    from pinsa.loop import CameraPerception, ScanRecord, run_episode
    from pinsa.sim.station import build_sim_station
    from pinsa.strategies.base import StrategyContext
    from pinsa.strategies.greedy import Greedy

    def geometric_median(P: np.ndarray) -> np.ndarray:
        z = np.median(P, axis=0)
        for _ in range(100):
            w = 1.0 / (np.linalg.norm(P - z, axis=1) + 1e-6)
            z = (P * w[:, None]).sum(axis=0) / w.sum()
        return z

    cfg = StationConfig()
    pairwise: list[float] = []
    floor: list[float] = []
    for seed in RESCAN_DOUGHS:
        rng = np.random.default_rng(seed)
        station = build_sim_station(cfg, rng)
        perception = CameraPerception(cfg)
        calibration: list[Any] = []  # from the markers, at the first scan (the camera is on)

        def on_scan(
            record: ScanRecord,
            presses: int,
            station: Any = station,
            perception: Any = perception,
            calibration: list[Any] = calibration,
            rng: np.random.Generator = rng,
        ) -> None:
            if not calibration:
                calibration.append(perception.calibrate(station.camera.capture()))
            P = []
            for _ in range(RESCANS):
                try:
                    frame = station.camera.capture()
                    P.append(perception.measure(frame, calibration[0], rng).highest_xy_m)
                except PinsaError:
                    continue
            Q = np.asarray(P)
            if len(Q) < 3:
                return
            d = np.linalg.norm(Q[:, None] - Q[None], axis=2)
            pairwise.append(float(d[np.triu_indices(len(Q), 1)].mean()))
            others = [geometric_median(np.delete(Q, i, 0)) for i in range(len(Q))]
            floor.append(float(np.mean([np.linalg.norm(Q[i] - m) for i, m in enumerate(others)])))

        context = StrategyContext.of(cfg)
        with station:
            run_episode(station, Greedy(context), cfg, rng, on_scan=on_scan)
    return {
        "pairwise_m": float(np.mean(pairwise)),
        "floor_m": float(np.mean(floor)),
        "floor_median_m": float(np.median(floor)),
        "scans": float(len(floor)),
    }


def _cm(v: float | None) -> str:
    return "-" if v is None else f"{v * 100:.2f} cm"


def run() -> str:
    """Measure and return the Markdown section."""
    OUT.mkdir(parents=True, exist_ok=True)
    station_rate = collection_speed("station")
    model_rate = collection_speed("model")
    station_path, station_wall = _dataset("station", STATION_PRESSES, 0)
    model_path, _ = _dataset("model", MODEL_PRESSES, 0)
    speeds = analysis_speed(station_path)
    rows = []
    for name, path in (("station", station_path), ("model", model_path)):
        an = run_analyze(AnalyzeJob(path, OUT / f"analysis_{name}", progress=False))
        tr = run_train(TrainJob(path, OUT / f"model_{name}.pt"))
        rows.append((name, load_dataset(path), an, tr))
    seeds = [rows[0][3]] + [
        run_train(
            TrainJob(station_path, OUT / f"model_station_split{s}.pt", seed=s, compare_plain=False)
        )
        for s in SPLIT_SEEDS[1:]
    ]
    no_twin = run_train(
        TrainJob(station_path, OUT / "model_station_no_twin.pt", twin=False, compare_plain=False)
    )
    noise = label_noise()
    lines = [
        "## Press-effect dataset, analysis and predictor (`pinsa.learning`)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_learning.py` "
        f"(station dataset: `PINSA_BENCH_PRESSES={STATION_PRESSES}`).",
        "",
        "| figure | value |",
        "|---|---|",
        f"| collection, simulated station (render, noise, markers, segmentation), median of "
        f"{len(SPEED_SEEDS)} x {SPEED_PRESSES['station']} presses (slowest) | "
        f"{station_rate[0]:.1f} presses/s ({station_rate[1]:.1f}) |",
        f"| collection, dough model only, median of {len(SPEED_SEEDS)} x "
        f"{SPEED_PRESSES['model']} presses (slowest) | {model_rate[0]:.0f} presses/s "
        f"({model_rate[1]:.0f}) |",
        f"| analysis per press, Delaunay (paper: 2 maps, 1 mm grid -> 65x65 of 5 mm), "
        f"one process, median of {ANALYSIS_REPEATS} x {ANALYSIS_SAMPLES} | "
        f"{speeds['delaunay'] * 1e3:.0f} ms |",
        f"| analysis per press, fast binning path | {speeds['bin'] * 1e3:.2f} ms "
        f"({speeds['delaunay'] / speeds['bin']:.0f}x faster) |",
    ]
    if station_wall > 60:
        lines.append(
            f"| collecting the {STATION_PRESSES}-press station dataset (this run) | "
            f"{station_wall:.0f} s |"
        )
    lines += [
        "",
        "| dataset | presses / doughs | r_area (paper 0.73) | r_depth (paper 0.58) | "
        "r fast path | predictor test error (paper 2.3 cm), median | baseline: highest before | "
        "baseline: highest excl. pressed | baseline: the twin's highest | paper's MLP | "
        "training time |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, ds, an, tr in rows:
        rep = tr.report
        fast = an.fast
        plain = rep.get("plain_paper_network") or {}
        fast_r = "-" if fast is None else f"{fast.area.r:.2f} / {fast.depth.r:.2f}"
        lines.append(
            f"| {name} | {ds.n_samples} / {ds.n_doughs} | {an.r_area:.2f} | {an.r_depth:.2f} | "
            f"{fast_r} | {_cm(rep['test_error_m'])}, {_cm(rep['test_error_median_m'])} | "
            f"{_cm(rep['baselines']['highest_before_m'])} | "
            f"{_cm(rep['baselines']['highest_before_excluding_pressed_m'])} "
            f"(r = {rep['baselines']['exclude_radius_m'] * 100:.1f} cm) | "
            f"{_cm(rep['baselines']['twin_highest_m'])} | "
            f"{_cm(plain.get('test_error_m'))} | {rep['train_time_s']:.0f} s "
            f"(heat map {rep['epochs']} epochs + paper's MLP, + {rep['prepare_time_s']:.0f} s "
            "features) |"
        )
    errs = np.array([t.test_error_m for t in seeds])
    twin_errs = np.array([t.report["baselines"]["twin_highest_m"] for t in seeds])
    excl_errs = np.array([t.baseline_excluding_m for t in seeds])
    lines += [
        "",
        f"Station data over {len(seeds)} split seeds {SPLIT_SEEDS} (each its own test doughs): "
        f"heat map {errs.mean() * 100:.2f} ± {errs.std(ddof=1) * 100:.2f} cm "
        f"({', '.join(f'{e * 100:.2f}' for e in errs)}); the twin's highest "
        f"{twin_errs.mean() * 100:.2f} cm; highest excl. pressed {excl_errs.mean() * 100:.2f} cm. "
        f"The heat map beats the twin's highest on {int((errs < twin_errs).sum())}/{len(seeds)} "
        f"seeds and the paper's 2.3 cm on {int((errs < PAPER_TEST_ERROR_M).sum())}/{len(seeds)}. "
        f"Without the twin (split seed 0): {_cm(no_twin.test_error_m)}.",
        "",
        f"Label noise ({int(noise['scans'])} scans of Greedy episodes on doughs "
        f"{RESCAN_DOUGHS}, {RESCANS} extra frames each): two frames of the same dough put the "
        f"highest point {_cm(noise['pairwise_m'])} apart on average, and one frame's highest "
        f"point lies {_cm(noise['floor_m'])} from the geometric median of the other frames "
        f"(median {_cm(noise['floor_median_m'])}). That is the size of the test error: most of "
        "what the predictor misses is where the noisy camera will put the highest point, not "
        "where the press moves it.",
    ]
    lines += [
        "",
        f"Paper: r_area {PAPER_R_AREA}, r_depth {PAPER_R_DEPTH}, predictor error "
        f"{PAPER_TEST_ERROR_M * 100:.1f} cm. Errors are mean Euclidean distances on the test "
        "doughs (never seen in training) to the highest point `measure` reports after the press. "
        "The predictor is the heat map of `pinsa.learning.heatmap` (a probability per 1 cm cell "
        "from the scan and the twin's forecast; the answer is its geometric median); 'the twin's "
        "highest' is the forecast alone (the dough model built from the scan, the press "
        "simulated on it); 'paper's MLP' is the paper's network (1227 -> 128 ReLU -> 2) "
        "regressing the xy directly, trained on the same split. Training on one core.",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
