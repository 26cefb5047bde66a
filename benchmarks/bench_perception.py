"""Perception benchmark: time per frame and accuracy of segment + measure + 35x35 map, vs Open3D.

Frames come from ``pinsa.perception.synthetic``: the station's 640x576 camera (f = 504 px) about
0.9 m from the board at ~50°, a ~5 cm lumpy dough dome at a random place and yaw, 1.5 mm depth
noise at 1 m, 1 % dropouts, 0.1 % outliers, flying pixels at depth edges, and clutter outside the
ROI (robot base, bowl, scraper). Both pipelines get extrinsics with a calibration-sized error
(0.5° tilt, 4 mm offset), so the plane each one fits is scored against the true board.

- ours: ``segment_dough`` (numpy RANSAC, 64 hypotheses scored on 4000 points, least-squares
  refit on all inliers) + ``measure`` + ``predictor_height_map`` (direct binning).
- Open3D (the paper's recipe): transform, crop, ``segment_plane`` (3 mm, 1000 iterations),
  dough = the RANSAC outliers, ``H = max z``, centroid and PCA of the points; the same 35x35
  binning. Skipped, with a note, when ``import open3d`` fails (``make bench-open3d``).

One thread for BLAS and OpenMP (set before numpy is imported when run as a script).
Run: ``python benchmarks/bench_perception.py`` (about a minute).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from pinsa.config import PerceptionConfig  # noqa: E402
from pinsa.geometry import make_transform, rot_x, rot_y  # noqa: E402
from pinsa.perception.heightmap import height_map, predictor_height_map  # noqa: E402
from pinsa.perception.measure import measure, principal_axis  # noqa: E402
from pinsa.perception.segment import segment_dough  # noqa: E402
from pinsa.perception.synthetic import (  # noqa: E402
    board_plane_in,
    default_view,
    dome_heights,
    render_cloud,
)

N_FRAMES = 6
REPEATS = 15
O3D_REPEATS = 7
O3D_ITERATIONS = 1000
CFG = PerceptionConfig()
GRID = np.arange(-0.2, 0.2001, 0.002)


@dataclass(frozen=True)
class Frame:
    """One rendered frame and its ground truth."""

    cloud: np.ndarray
    T_used: np.ndarray
    plane: np.ndarray  # true board plane in the T_used frame (n, offset)
    heights: np.ndarray
    truth_centroid: tuple[float, float]
    truth_axis: tuple[float, float]


def _frames() -> list[Frame]:
    T_true, K = default_view()
    error = make_transform(rot_x(np.radians(0.4)) @ rot_y(np.radians(-0.3)), [0.002, -0.001, 0.004])
    T_used = error @ T_true
    X, Y = np.meshgrid(GRID, GRID)
    frames = []
    for seed in range(N_FRAMES):
        rng = np.random.default_rng(seed)
        h = dome_heights(
            GRID,
            GRID,
            center_xy_m=tuple(rng.uniform(-0.05, 0.05, 2)),
            semi_axes_m=(rng.uniform(0.075, 0.095), rng.uniform(0.045, 0.06)),
            yaw_rad=rng.uniform(0, np.pi),
            peak_m=rng.uniform(0.045, 0.055),
            lumps=4,
            rng=rng,
        )
        cloud = render_cloud(h, GRID, GRID, T_true, K, rng)
        fp = h > CFG.above_plane_m
        c, a = principal_axis(np.column_stack([X[fp], Y[fp]]))
        frames.append(Frame(cloud, T_used, board_plane_in(T_used, T_true), h, c, a))
    return frames


def _time_ms(fn: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """(median ms, fastest ms, result) over ``repeats`` runs after one warm-up run."""
    out = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, min(times) * 1e3, out


def _median_ms(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    median, _, out = _time_ms(fn, repeats)
    return median, out


def _plane_err(normal: np.ndarray, offset: float, truth: np.ndarray) -> tuple[float, float]:
    n = normal / np.linalg.norm(normal)
    if n[2] < 0:
        n, offset = -n, -offset
    offset /= np.linalg.norm(normal)
    angle = float(np.degrees(np.arccos(np.clip(n @ truth[:3], -1.0, 1.0))))
    return angle, abs(offset - float(truth[3])) * 1e3


def _axis_err_deg(a: tuple[float, float], b: tuple[float, float]) -> float:
    d = abs(np.degrees(np.arctan2(a[1], a[0]) - np.arctan2(b[1], b[0]))) % 180.0
    return float(min(d, 180.0 - d))


def _ours(f: Frame) -> dict[str, float]:
    def seg() -> Any:
        return segment_dough(f.cloud, f.T_used, CFG, np.random.default_rng(0))

    def full() -> Any:
        cloud = seg()
        state = measure(cloud)
        return cloud, state, predictor_height_map(cloud.points_m, state.centroid_xy_m)

    t_all, best, (cloud, state, _) = _time_ms(full, REPEATS)
    t_seg, _ = _median_ms(seg, REPEATS)
    t_meas, _ = _median_ms(lambda: measure(cloud), REPEATS)
    t_map, _ = _median_ms(
        lambda: predictor_height_map(cloud.points_m, state.centroid_xy_m), REPEATS
    )
    t_del, _ = _median_ms(
        lambda: height_map(cloud.points_m, state.centroid_xy_m, 35, 0.01, method="delaunay"), 3
    )
    angle, offset = _plane_err(np.array(cloud.plane.normal), cloud.plane.offset_m, f.plane)
    return {
        "total": t_all,
        "best": best,
        "segment": t_seg,
        "measure": t_meas,
        "map": t_map,
        "delaunay": t_del,
        "angle": angle,
        "offset": offset,
        "dH": (state.height_m - float(f.heights.max())) * 1e3,
        "dc": float(np.hypot(*np.subtract(state.centroid_xy_m, f.truth_centroid))) * 1e3,
        "da": _axis_err_deg(state.axis_xy, f.truth_axis),
    }


def _open3d(f: Frame, o3d: Any, clean: bool) -> dict[str, float]:
    x0, x1, y0, y1, z0, z1 = CFG.roi_m
    box = o3d.geometry.AxisAlignedBoundingBox(np.array([x0, y0, z0]), np.array([x1, y1, z1]))

    def seg() -> tuple[np.ndarray, np.ndarray]:
        flat = f.cloud.reshape(-1, 3)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(flat[flat[:, 2] > 0]))
        pcd.transform(f.T_used)
        roi = pcd.crop(box)
        o3d.utility.random.seed(0)
        model, inliers = roi.segment_plane(
            distance_threshold=CFG.ransac_inlier_m, ransac_n=3, num_iterations=O3D_ITERATIONS
        )
        dough = roi.select_by_index(inliers, invert=True)
        if clean:
            dough, _ = dough.remove_statistical_outlier(nb_neighbors=20, std_ratio=2.0)
        return np.asarray(model), np.asarray(dough.points)

    def full() -> tuple[np.ndarray, float, tuple, tuple, np.ndarray]:
        model, pts = seg()
        H = float(pts[:, 2].max())  # the paper's H = max z
        centroid, axis = principal_axis(pts[:, :2])
        return model, H, centroid, axis, predictor_height_map(pts, centroid)

    t_all, best, (model, H, centroid, axis, _) = _time_ms(full, O3D_REPEATS)
    t_seg, _ = _median_ms(seg, O3D_REPEATS)
    angle, offset = _plane_err(model[:3], float(model[3]), f.plane)
    return {
        "total": t_all,
        "best": best,
        "segment": t_seg,
        "angle": angle,
        "offset": offset,
        "dH": (H - float(f.heights.max())) * 1e3,
        "dc": float(np.hypot(*np.subtract(centroid, f.truth_centroid))) * 1e3,
        "da": _axis_err_deg(axis, f.truth_axis),
    }


def _machine() -> str:
    from run_all import machine  # the one description of the machine, beside this file

    return machine()


def _med(rows: list[dict[str, float]], key: str) -> float:
    return statistics.median(r[key] for r in rows)


def _worst(rows: list[dict[str, float]], key: str) -> float:
    return max(abs(r[key]) for r in rows)


def run() -> str:
    """Markdown section with the figures."""
    frames = _frames()
    n_valid = int(np.median([np.count_nonzero(f.cloud[..., 2]) for f in frames]))
    ours = [_ours(f) for f in frames]
    try:
        import open3d as o3d

        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        theirs: list[dict[str, float]] | None = [_open3d(f, o3d, False) for f in frames]
        cleaned = [_open3d(f, o3d, True) for f in frames]
        o3d_note = f"Open3D {o3d.__version__}"
    except ImportError as exc:
        theirs = cleaned = None
        o3d_note = f"Open3D not installed ({exc}); run `make bench-open3d` to compare"

    lines = [
        "## Perception: segment + measure + 35x35 height map per frame",
        "",
        f"{N_FRAMES} rendered 640x576 frames ({n_valid} valid points each, median), ~5 cm dough,"
        " 1.5 mm noise at 1 m, outliers, flying pixels, clutter; extrinsics off by 0.5° / 4 mm."
        f" Times: median of {REPEATS} runs per frame (Open3D {O3D_REPEATS}), then the median over"
        " frames, and the fastest single run in brackets (the machine is shared); one thread"
        " (OMP/OpenBLAS = 1). Errors: median over frames (worst in brackets).",
        "",
        "| pipeline | ms/frame (fastest) | segment ms | plane normal error ° |"
        " plane offset error mm | H error mm | centroid error mm | axis error ° |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def row(name: str, r: list[dict[str, float]]) -> str:
        return (
            f"| {name} | {_med(r, 'total'):.1f} ({min(x['best'] for x in r):.1f}) |"
            f" {_med(r, 'segment'):.1f} |"
            f" {_med(r, 'angle'):.3f} ({_worst(r, 'angle'):.3f}) |"
            f" {_med(r, 'offset'):.2f} ({_worst(r, 'offset'):.2f}) |"
            f" {_med(r, 'dH'):+.1f} ({_worst(r, 'dH'):.1f}) |"
            f" {_med(r, 'dc'):.1f} ({_worst(r, 'dc'):.1f}) |"
            f" {_med(r, 'da'):.1f} ({_worst(r, 'da'):.1f}) |"
        )

    lines.append(row("pinsa (numpy)", ours))
    if theirs is not None and cleaned is not None:
        lines.append(row(f"Open3D, paper recipe (segment_plane, {O3D_ITERATIONS} it.)", theirs))
        lines.append(row("Open3D, same + remove_statistical_outlier(20, 2)", cleaned))
    lines += [
        "",
        f"Our steps: segment {_med(ours, 'segment'):.1f} ms, measure {_med(ours, 'measure'):.1f}"
        f" ms, 35x35 map by binning {_med(ours, 'map'):.2f} ms (the paper's Delaunay path:"
        f" {_med(ours, 'delaunay'):.0f} ms).",
    ]
    if theirs is not None and cleaned is not None:
        lines.append(
            f"Open3D / ours, whole frame: {_med(theirs, 'total') / _med(ours, 'total'):.1f}x"
            f" (with the outlier filter {_med(cleaned, 'total') / _med(ours, 'total'):.1f}x;"
            f" {o3d_note}). The Open3D rows follow the paper: dough = the RANSAC outliers,"
            " H = max z, centroid and axis from the raw points, so stray points in the ROI and"
            " the camera's denser sampling of the near slope show up in their errors; ours are"
            " the robust height and the occlusion-completed footprint"
            " (`pinsa.perception.measure`)."
        )
    else:
        lines.append(f"Open3D comparison skipped: {o3d_note}.")
    lines += [
        "",
        f"Machine: {_machine()}, numpy {np.__version__}. "
        "Command: `python benchmarks/bench_perception.py`.",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
