"""How far the measured H reads from the dough's true top, per scan, on the simulated station.

Greedy episodes under the paper's rule (``confirm_frames = 0``, so every scan is one frame), seeds
20-29 (disjoint from Table 1's 0-19), timing ``paper``: after each scan, the scan's H minus the
simulator's true highest cell at that moment. This is the figure the README's "When is it flat?"
quotes; the fused-burst figure (``[task] flat_bias_m``) is ``pinsa.task``'s.

Run: ``python benchmarks/bench_height_error.py`` (about a minute on one core).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import machine, station_with

# isort: split
import numpy as np

from pinsa.backends.factory import open_station
from pinsa.config import load_station
from pinsa.loop import ScanRecord, run_episode
from pinsa.strategies import StrategyContext, make_strategy

SEEDS = range(20, 30)
#: "near the threshold": the true top within this of H_th, where the flat decision is made.
NEAR_M = 0.003


def scan_errors() -> tuple[np.ndarray, np.ndarray]:
    """(measured H - true top, true top) per scan over the seeds, metres."""
    config = station_with(task={"confirm_frames": 0})
    errors, truths = [], []
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        strategy = make_strategy("greedy", StrategyContext.of(config))
        station = open_station(config, rng)
        assert station.truth is not None

        def on_scan(record: ScanRecord, presses: int, truth=station.truth) -> None:
            true_m = float(truth.height_m())
            errors.append(record.height_m - true_m)
            truths.append(true_m)

        with station:
            run_episode(station, strategy, config, rng, on_scan=on_scan)
    return np.asarray(errors), np.asarray(truths)


def _row(name: str, e: np.ndarray) -> str:
    mm = 1000 * e
    return (
        f"| {name} | {mm.size} | {mm.mean():+.2f} | {mm.std():.2f} | "
        f"{np.percentile(np.abs(mm), 95):.2f} | {np.abs(mm).max():.2f} |"
    )


def run() -> str:
    """Markdown section with the figures."""
    errors, truths = scan_errors()
    near = np.abs(truths - load_station(None).task.height_threshold_m) <= NEAR_M
    return (
        "\n".join(
            [
                "## Measured H against the true top, one frame a scan (`bench_height_error`)",
                "",
                f"Greedy under the paper's rule (one frame a scan), seeds {SEEDS.start}-"
                f"{SEEDS.stop - 1}, timing `paper`: each scan's H minus the simulator's true "
                "highest cell then. Positive: H reads high.",
                "",
                "| scans | n | mean [mm] | sd [mm] | p95 abs [mm] | max abs [mm] |",
                "|---|---|---|---|---|---|",
                _row("every scan", errors),
                _row(f"true top within {NEAR_M * 1000:g} mm of H_th", errors[near]),
                "",
                "A single frame's H is within about 1 mm of the truth (sd), either way: that is "
                "why the default flat rule confirms a flat reading with a fused burst and a "
                "margin (`pinsa.task`).",
                "",
                f"Machine: {machine()}. Command: `python benchmarks/bench_height_error.py`.",
            ]
        )
        + "\n"
    )


if __name__ == "__main__":
    print(run())
