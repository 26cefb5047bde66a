"""Scan bursts: what fusing N depth frames per scan does to H and the highest point, and its cost.

A static dough is scanned ``BURSTS`` times with N = 1, 3, 5, 10 frames per scan
(``[perception] scan_frames``); each scan goes through ``CameraPerception.measure`` as the loop
calls it (N = 1: the frame alone; N > 1: fused per pixel first, ``pinsa.perception.fusion``).
Two sources of frames:

- synthetic (``pinsa.testing.clouds``): the station's camera, a ~5 cm lumpy dough, one
  exact depth render and independent sensor noise per frame (1.5 mm at 1 m, dropouts,
  outliers, flying pixels); two doughs; the true peak is known exactly;
- the simulated station (``pinsa.sim``, ``[camera] renderer = "fast"``), calibrated from its
  markers: MuJoCo's depth with the station's noise model (sigma ~ z^2, 1 mm quantisation,
  flying pixels); the true height is the dough model's. Skipped without a headless GL.

Per N: H's error against the truth (mean over scans: a bias) and its spread (standard
deviation over scans), the highest point's spread (RMS distance from its mean position), the
standard error ``measure`` reports (mean) and the spread / reported ratio (1 is a calibrated
standard error), and the cost: N frames at 30 fps, plus the perception (gather, fuse, check,
segment, measure; median, one core), the fusion alone and the segmentation and measurement of
the fused frame alone.
Run: ``python benchmarks/bench_fusion.py`` (a few minutes).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import machine, station_with

# isort: split
import statistics
import time
from collections.abc import Callable

import numpy as np

from pinsa.config import StationConfig
from pinsa.errors import HardwareError
from pinsa.perception.fusion import fuse_depths
from pinsa.perception.measure import measure
from pinsa.perception.pipeline import CameraPerception
from pinsa.perception.segment import segment_dough
from pinsa.testing.clouds import (
    cloud_from_depth,
    default_view,
    dome_heights,
    render_depth,
    sensor_depth,
)
from pinsa.types import Calibration, Frame

FRAMES = (1, 3, 5, 10)
BURSTS = 20
SIM_BURSTS = 10
FPS = 30.0
GRID = np.arange(-0.2, 0.2001, 0.002)
CONFIG = StationConfig()

#: A source of frames: (next frame, calibration, true peak height).
Source = tuple[Callable[[], Frame], Calibration, float]


def _synthetic(seed: int) -> Source:
    T, K = default_view()
    rng = np.random.default_rng(seed)
    h = dome_heights(
        GRID,
        GRID,
        center_xy_m=tuple(rng.uniform(-0.04, 0.04, 2)),
        yaw_rad=rng.uniform(0, np.pi),
        peak_m=rng.uniform(0.045, 0.055),
        lumps=4,
        rng=rng,
    )
    exact = render_depth(h, GRID, GRID, T, K)
    image = np.zeros(exact.shape, np.uint8)

    def frame() -> Frame:
        d = sensor_depth(exact, rng).astype(np.float32)
        return Frame(d, cloud_from_depth(d, K), image, K, 0.0)

    return frame, Calibration(T, T, 0.0, (0, 1)), float(h.max())


def _scans(source: Source, n: int, bursts: int) -> dict[str, float]:
    frame, cal, peak = source
    perception = CameraPerception(CONFIG)
    H, se, xy, t_scan, t_fuse, t_seg = [], [], [], [], [], []
    for b in range(bursts):
        frames = [frame() for _ in range(n)]
        rng = np.random.default_rng(b)
        t0 = time.perf_counter()
        state = perception.measure(frames[0], cal, rng, frames[1:])
        t_scan.append(time.perf_counter() - t0)
        view = perception._view(frames[0].intrinsics, cal)
        stack = np.stack([np.take(f.depth_m, view.box.index) for f in frames])
        t0 = time.perf_counter()
        fused = fuse_depths(stack) if n > 1 else None
        t_fuse.append(time.perf_counter() - t0)
        depth = fused.depth_m if fused is not None else stack[0]
        points = view.box.rays * depth[:, None]
        t0 = time.perf_counter()
        measure(segment_dough(points, cal.T_board_camera, CONFIG.perception, rng))
        t_seg.append(time.perf_counter() - t0)
        H.append(state.height_m)
        se.append(state.height_se_m)
        xy.append(state.highest_xy_m)
    h, p = np.array(H), np.array(xy)
    return {
        "bias": (float(h.mean()) - peak) * 1e3,
        "sd": float(h.std(ddof=1)) * 1e3,
        "xy": float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1)))) * 1e3,
        "se": float(np.nanmean(se)) * 1e3,
        "scan_ms": statistics.median(t_scan) * 1e3,
        "fuse_ms": statistics.median(t_fuse) * 1e3,
        "seg_ms": statistics.median(t_seg) * 1e3,
    }


def _sim_rows() -> tuple[list[tuple[int, list[dict[str, float]]]], str]:
    """The rows for the simulated station's camera, calibrated from its markers, or why not."""
    from pinsa.sim.station import build_sim_station

    cfg = station_with(camera={"renderer": "fast"})
    station = build_sim_station(cfg, np.random.default_rng(0))
    try:
        with station:
            cal = CameraPerception(cfg).calibrate(station.camera.capture())
            assert station.truth is not None
            source = (station.camera.capture, cal, float(station.truth.height_m()))
            return [(n, [_scans(source, n, SIM_BURSTS)]) for n in FRAMES], ""
    except HardwareError as exc:
        return [], str(exc)


def _table(rows: list[tuple[int, list[dict[str, float]]]]) -> list[str]:
    lines = [
        "| N | H error mm (bias) | H spread mm (sd) | highest point spread mm |"
        " reported SE mm | spread / SE | capture at 30 fps ms | perception ms | of which"
        " fusion ms | segment + measure of the fused frame ms |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, parts in rows:

        def avg(key: str, parts: list[dict[str, float]] = parts) -> float:
            return float(np.mean([p[key] for p in parts]))

        lines.append(
            f"| {n} | {avg('bias'):+.2f} | {avg('sd'):.2f} | {avg('xy'):.1f} | {avg('se'):.2f} |"
            f" {avg('sd') / avg('se'):.2f} | {n / FPS * 1e3:.0f} | {avg('scan_ms'):.1f} |"
            f" {avg('fuse_ms'):.1f} | {avg('seg_ms'):.1f} |"
        )
    return lines


def run() -> str:
    """Markdown section with the figures."""
    synthetic = [_synthetic(seed) for seed in (0, 1)]
    lines = [
        "## Scan bursts: N fused frames per scan (`[perception] scan_frames`)",
        "",
        f"A static dough scanned {BURSTS} times per N (two doughs, averaged), synthetic frames"
        " with independent noise (station camera, 1.5 mm at 1 m, dropouts, outliers, flying"
        " pixels). Spread = standard deviation over the scans; the reported SE is"
        " `DoughState.height_se_m` (one frame: the depth noise around the highest cell;"
        " fused: the burst's per-pixel spread), spread / SE = 1 for a calibrated one.",
        "",
        *_table([(n, [_scans(s, n, BURSTS) for s in synthetic]) for n in FRAMES]),
    ]
    rows, why = _sim_rows()
    if not rows:
        lines += ["", f"Simulated station skipped: {why}."]
    else:
        lines += [
            "",
            f"The simulated station (`pinsa.sim`, fast renderer, calibrated from its markers),"
            f" one dough, {SIM_BURSTS} scans per N; depth noise ~1.2 mm at 0.9 m quantised to"
            " 1 mm; truth = the dough model's height:",
            "",
            *_table(rows),
        ]
    lines += [
        "",
        "The capture column is the camera's time alone (N frames at 30 fps); the perception"
        " column is one core's work per scan. N = 1 is today's path (no fusion).",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_fusion.py`.",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
