"""Perception benchmark: segment + measure per frame on several scenes, against Open3D at its best.

Frames come from ``pinsa.testing.clouds``: the station's 640x576 camera (f = 504 px), a
~5 cm lumpy dough dome at a random place and yaw (three per scene), 1.5 mm depth noise at 1 m,
1 % dropouts, 0.1 % outliers, flying pixels at depth edges, clutter outside the ROI (robot
base, bowl, scraper) on an endless table. Both pipelines get extrinsics with a
calibration-sized error (0.5° tilt, 4 mm offset), so the plane each one fits is scored against
the true board. Scenes (``SCENES``): the station's camera (~0.9 m, 41° off vertical); the same
through the Azure Kinect's distorted lens; a full-view table seen from 1 m at 20°, 30° and 45°
off vertical (the ROI is a sixth of the image or less); a shallow camera (60°); a dough
reaching the ROI's side.

- ours: ``CameraPerception.measure`` as the loop calls it (frame checks, ``segment_dough`` on
  the pixels that can see the ROI box, computed once per calibration, ``measure``), cache warm,
  compiled (``pinsa.perception.segment_kernels``, ``measure_kernels``) and its numpy reference
  (inside ``pinsa.dough.grid.reference_kernels()``), alternating on the same frame; the two
  are checked to give the same cloud, plane and state bit for bit. "whole frame" is
  ``segment_dough`` + ``measure`` on every pixel (compiled), as before the pixel mask: the
  result is checked to be bit for bit the same.
- Open3D at its best: crop first (the faster of cropping the camera-frame cloud with an
  ``OrientedBoundingBox`` before transforming the crop, and transforming the cloud then
  cropping an ``AxisAlignedBoundingBox``), then ``segment_plane`` (3 mm, 3 points) with the
  fewest iterations that reach our plane accuracy on that frame: the plane's worst height
  error over the ROI (offset error + half-diagonal x tan(angle error)), worst of
  ``O3D_SEEDS`` seeds, within ``PLANE_TOL_MM`` of ours. Where no iteration count of
  ``O3D_SWEEP`` gets there, the fewest iterations as accurate as 1000 (marked *). Then the
  paper's measurement: dough = the RANSAC outliers, H = their highest distance above the
  fitted plane, centroid and axis by PCA of their xy.
- Open3D, paper recipe: the same with 1000 iterations.

Times: every pipeline (ours compiled, ours numpy, ours whole frame, Open3D best, Open3D 1000)
runs once in turn on a frame, ``REPEATS`` rounds, so that a shared machine's load falls on all
alike; median and 90th percentile over the rounds of the scene's frames together (Open3D's
crop is chosen on ``O3D_REPEATS`` runs of each). One thread (OMP/OpenBLAS = 1: ``common``,
imported before numpy). Then the first call in a fresh process, where the kernels are compiled
(empty ``NUMBA_CACHE_DIR``) or loaded from the cache, and numpy's rounding is probed
(``pinsa.perception.segment.arithmetic``).
Run: ``python benchmarks/bench_perception.py`` (a few minutes).
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import first_calls, machine

# isort: split
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pinsa.config import StationConfig
from pinsa.dough.grid import reference_kernels
from pinsa.geometry import invert, make_transform, rot_x, rot_y
from pinsa.perception.measure import measure, principal_axis
from pinsa.perception.pipeline import CameraPerception
from pinsa.perception.pixels import roi_box_pixels
from pinsa.perception.segment import roi_touched, segment_dough
from pinsa.testing.clouds import (
    board_plane_in,
    default_view,
    dome_heights,
    render_cloud,
    view_from,
)
from pinsa.types import Calibration, DoughState, Frame, Intrinsics

DOUGHS_PER_SCENE = 3
REPEATS = 21
O3D_REPEATS = 7
O3D_SEEDS = 5
O3D_SWEEP = (3, 4, 6, 8, 12, 16, 24, 32, 64, 128, 256, 1000)
#: Open3D "reaches our plane accuracy" within this many mm of height anywhere in the ROI.
PLANE_TOL_MM = 0.1
#: The speed target of issue 24: ours at least this many times faster than Open3D at its best.
TARGET_X = 5.0
CONFIG = StationConfig()
CFG = CONFIG.perception
GRID = np.arange(-0.2, 0.2001, 0.002)
#: The dough grid of a scene whose dough reaches past the ROI's sides (x, y = +-0.22 m).
WIDE_GRID = np.arange(-0.26, 0.2601, 0.002)
_, STATION_K = default_view()
#: One Azure Kinect DK's depth lens (NFOV unbinned), as the device reports it.
KINECT_K = Intrinsics(
    640, 576, 504.6, 504.7, 332.8, 348.8,
    (0.548, -0.021, 0.0, 0.0, -0.0027, 0.890, 0.086, -0.0139),
)  # fmt: skip


@dataclass(frozen=True)
class Scene:
    """A camera pose, a lens and where the doughs lie."""

    name: str
    T_board_camera: np.ndarray
    intrinsics: Intrinsics
    centre_range_m: tuple[tuple[float, float], tuple[float, float]] = ((-0.05, 0.05), (-0.05, 0.05))
    grid: np.ndarray = field(default_factory=lambda: GRID)


SCENES = (
    Scene("station camera (today's)", default_view()[0], STATION_K),
    Scene("station camera, Kinect lens", default_view()[0], KINECT_K),
    Scene("full-view table, 20°", view_from(20.0, 1.0), STATION_K),
    Scene("full-view table, 30°", view_from(30.0, 1.0), STATION_K),
    Scene("full-view table, 45°", view_from(45.0, 1.0), STATION_K),
    Scene("shallow camera, 60°", view_from(60.0, 0.9), STATION_K),
    Scene(
        "dough at the ROI's edge",
        default_view()[0],
        STATION_K,
        ((0.165, 0.175), (-0.03, 0.03)),
        WIDE_GRID,
    ),
)


@dataclass(frozen=True)
class Shot:
    """One rendered frame and its ground truth."""

    frame: Frame
    calibration: Calibration
    plane: np.ndarray  # true board plane in the T_used frame (n, offset)
    peak_m: float
    truth_centroid: tuple[float, float]
    truth_axis: tuple[float, float]


def _shots(scene: Scene) -> list[Shot]:
    T_true, K = scene.T_board_camera, scene.intrinsics
    error = make_transform(rot_x(np.radians(0.4)) @ rot_y(np.radians(-0.3)), [0.002, -0.001, 0.004])
    T_used = error @ T_true
    grid = scene.grid
    X, Y = np.meshgrid(grid, grid)
    shots = []
    for seed in range(DOUGHS_PER_SCENE):
        rng = np.random.default_rng(seed)
        (x0, x1), (y0, y1) = scene.centre_range_m
        h = dome_heights(
            grid,
            grid,
            center_xy_m=(rng.uniform(x0, x1), rng.uniform(y0, y1)),
            semi_axes_m=(rng.uniform(0.075, 0.095), rng.uniform(0.045, 0.06)),
            yaw_rad=rng.uniform(0, np.pi),
            peak_m=rng.uniform(0.045, 0.055),
            lumps=4,
            rng=rng,
        )
        cloud = render_cloud(h, grid, grid, T_true, K, rng)
        frame = Frame(cloud[..., 2].copy(), cloud, np.zeros(cloud.shape[:2], np.uint8), K, 0.0)
        fp = h > CFG.above_plane_m
        c, a = principal_axis(np.column_stack([X[fp], Y[fp]]))
        cal = Calibration(T_used, T_used, 0.1, (0, 1))
        shots.append(Shot(frame, cal, board_plane_in(T_used, T_true), float(h.max()), c, a))
    return shots


def _time_ms(fn: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """(median ms, fastest ms, result) over ``repeats`` runs after one warm-up run."""
    out = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3, min(times) * 1e3, out


def _plane_err(normal: np.ndarray, offset: float, truth: np.ndarray) -> tuple[float, float]:
    """(angle error °, offset error mm) of a plane against the true board."""
    n = np.asarray(normal, dtype=float)
    norm = float(np.linalg.norm(n))
    n, offset = n / norm, offset / norm
    if n[2] < 0:
        n, offset = -n, -offset
    angle = float(np.degrees(np.arccos(np.clip(n @ truth[:3], -1.0, 1.0))))
    return angle, abs(offset - float(truth[3])) * 1e3


def _plane_height_err_mm(angle_deg: float, offset_mm: float) -> float:
    """Worst height error the plane makes anywhere in the ROI (at its corners)."""
    x0, x1, y0, y1 = CFG.roi_m[:4]
    half_diagonal_mm = 0.5 * float(np.hypot(x1 - x0, y1 - y0)) * 1e3
    return offset_mm + half_diagonal_mm * float(np.tan(np.radians(angle_deg)))


def _axis_err_deg(a: tuple[float, float], b: tuple[float, float]) -> float:
    d = abs(np.degrees(np.arctan2(a[1], a[0]) - np.arctan2(b[1], b[0]))) % 180.0
    return float(min(d, 180.0 - d))


def _accuracy(
    s: Shot, normal: Any, offset: float, H: float, centroid: Any, axis: Any
) -> dict[str, float]:
    angle, off = _plane_err(np.asarray(normal), offset, s.plane)
    return {
        "angle": angle,
        "offset": off,
        "plane_h": _plane_height_err_mm(angle, off),
        "dH": (H - s.peak_m) * 1e3,
        "dc": float(np.hypot(*np.subtract(centroid, s.truth_centroid))) * 1e3,
        "da": _axis_err_deg(axis, s.truth_axis),
    }


def _cloud_bytes(state: DoughState) -> tuple[Any, ...]:
    c = state.cloud
    floats = [state.height_m, *state.highest_xy_m, *state.centroid_xy_m, *state.axis_xy]
    floats.append(state.height_se_m)
    return (
        c.points_m.tobytes(),
        c.plane,
        c.n_roi_points,
        c.viewpoint_m,
        np.array(floats).tobytes(),
    )


def _ours(s: Shot) -> dict[str, Any]:
    perception = CameraPerception(CONFIG)
    T = s.calibration.T_board_camera

    def scan() -> DoughState:
        return perception.measure(s.frame, s.calibration, np.random.default_rng(0))

    def scan_reference() -> DoughState:
        with reference_kernels():
            return scan()

    def whole() -> DoughState:
        return measure(segment_dough(s.frame.points_m, T, CFG, np.random.default_rng(0)))

    t_mask0 = time.perf_counter()
    pixels = roi_box_pixels(s.frame.intrinsics, T, CFG.roi_m)
    t_mask = (time.perf_counter() - t_mask0) * 1e3
    state, reference, before = scan(), scan_reference(), whole()  # warm: kernels, pixel cache
    same = (
        np.array_equal(state.cloud.points_m, before.cloud.points_m)
        and state.cloud.plane == before.cloud.plane
        and (state.height_m, state.highest_xy_m, state.centroid_xy_m, state.axis_xy)
        == (before.height_m, before.highest_xy_m, before.centroid_xy_m, before.axis_xy)
    )
    plane = state.cloud.plane
    acc = _accuracy(s, plane.normal, plane.offset_m, state.height_m, state.centroid_xy_m,
                    state.axis_xy)  # fmt: skip
    return {
        "fns": {"fast": scan, "ref": scan_reference, "whole": whole},
        "mask_ms": t_mask,
        "pixels": int(pixels.index.size),
        "roi_points": state.cloud.n_roi_points,
        "valid": int(np.count_nonzero(s.frame.depth_m > 0)),
        "same": same,
        "same_ref": _cloud_bytes(state) == _cloud_bytes(reference),
        "clipped": bool(roi_touched(state.cloud, CFG.roi_m)),
        **acc,
    }


_FIRST_CALL = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from pinsa.config import StationConfig
from pinsa.perception.pipeline import CameraPerception
from pinsa.types import Calibration, Frame, Intrinsics
t1 = time.perf_counter()
d = np.load(sys.argv[1])
k = d["k"].tolist()
K = Intrinsics(int(k[0]), int(k[1]), *k[2:6], tuple(k[6:]))
frame = Frame(d["depth"], d["points"], np.zeros(d["depth"].shape, np.uint8), K, 0.0)
cal = Calibration(d["T"], d["T"], 0.1, (0, 1))
p = CameraPerception(StationConfig())
t2 = time.perf_counter()
p.measure(frame, cal, np.random.default_rng(0))
t3 = time.perf_counter()
p.measure(frame, cal, np.random.default_rng(0))
t4 = time.perf_counter()
print(json.dumps([t1 - t0, t3 - t2, t4 - t3, "numba" in sys.modules]))
"""


def _first_calls(s: Shot) -> list[tuple[str, list[Any]]]:
    """Import and first two scans in fresh processes: cold cache, warm cache, reference."""
    k = s.frame.intrinsics
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "frame.npz"
        np.savez(
            data,
            depth=s.frame.depth_m,
            points=s.frame.points_m,
            T=s.calibration.T_board_camera,
            k=np.array([k.width, k.height, k.fx, k.fy, k.cx, k.cy, *k.distortion]),
        )
        return first_calls(_FIRST_CALL, data)


def _o3d_crops(s: Shot, o3d: Any) -> dict[str, Callable[[], Any]]:
    """The two ways of getting Open3D's board-frame ROI cloud, each from the raw frame."""
    x0, x1, y0, y1, z0, z1 = CFG.roi_m
    T = s.calibration.T_board_camera
    lo, hi = np.array([x0, y0, z0]), np.array([x1, y1, z1])
    aabb = o3d.geometry.AxisAlignedBoundingBox(lo, hi)
    T_cam_board = invert(T)
    obb = o3d.geometry.OrientedBoundingBox(
        T_cam_board[:3, :3] @ (0.5 * (lo + hi)) + T_cam_board[:3, 3],
        T_cam_board[:3, :3],
        hi - lo,
    )

    def cloud() -> Any:
        flat = s.frame.points_m.reshape(-1, 3)
        valid = flat[flat[:, 2] > 0].astype(np.float64)
        return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(valid))

    def transform_then_crop() -> Any:
        pcd = cloud()
        pcd.transform(T)
        return pcd.crop(aabb)

    def crop_then_transform() -> Any:
        roi = cloud().crop(obb)
        roi.transform(T)
        return roi

    return {"transform, crop": transform_then_crop, "crop (OBB), transform": crop_then_transform}


def _o3d_run(s: Shot, o3d: Any, crop: Callable[[], Any], iterations: int) -> dict[str, Any]:
    def full() -> tuple[np.ndarray, float, Any, Any]:
        roi = crop()
        o3d.utility.random.seed(0)
        model, inliers = roi.segment_plane(
            distance_threshold=CFG.ransac_inlier_m, ransac_n=3, num_iterations=iterations
        )
        pts = np.asarray(roi.select_by_index(inliers, invert=True).points)
        model = np.asarray(model)
        if model[2] < 0:  # Open3D's normal may point down; the dough lies above the board
            model = -model
        height = (pts @ model[:3] + model[3]) / np.linalg.norm(model[:3])
        H = float(np.max(height))  # the paper's H = max z, above the fitted plane
        centroid, axis = principal_axis(pts[:, :2])
        return model, H, centroid, axis

    model, H, centroid, axis = full()
    return {"fn": full, **_accuracy(s, model[:3], float(model[3]), H, centroid, axis)}


def _o3d_best_iterations(s: Shot, o3d: Any, roi: Any, target_mm: float) -> tuple[int, bool]:
    """Fewest iterations whose worst plane (over seeds) is within the target, and whether any."""
    worst = {}
    for iterations in O3D_SWEEP:
        errs = []
        for seed in range(O3D_SEEDS):
            o3d.utility.random.seed(seed)
            model, _ = roi.segment_plane(CFG.ransac_inlier_m, 3, iterations)
            model = np.asarray(model)
            errs.append(_plane_height_err_mm(*_plane_err(model[:3], float(model[3]), s.plane)))
        worst[iterations] = max(errs)
    for iterations in O3D_SWEEP:
        if worst[iterations] <= target_mm:
            return iterations, True
    fallback = worst[1000] + PLANE_TOL_MM
    return next(i for i in O3D_SWEEP if worst[i] <= fallback), False


def _open3d(s: Shot, o3d: Any, ours: dict[str, Any]) -> dict[str, dict[str, Any]]:
    crops = _o3d_crops(s, o3d)
    crop_ms = {name: _time_ms(fn, O3D_REPEATS)[0] for name, fn in crops.items()}
    crop_name = min(crop_ms, key=lambda k: crop_ms[k])
    crop = crops[crop_name]
    iterations, reached = _o3d_best_iterations(s, o3d, crop(), ours["plane_h"] + PLANE_TOL_MM)
    best = _o3d_run(s, o3d, crop, iterations)
    paper = _o3d_run(s, o3d, crops["transform, crop"], 1000)
    best |= {"iterations": iterations, "reached": reached, "crop": crop_name}
    return {"best": best, "paper": paper}


def _timed(fns: dict[str, Callable[[], Any]], repeats: int) -> dict[str, list[float]]:
    """Times (ms) of each of ``fns`` over ``repeats`` rounds, one run of each a round, in turn.

    Taking turns lets the load of a shared machine fall on all of them alike, so their ratios
    hold better than their times.
    """
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for key, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[key].append((time.perf_counter() - t0) * 1e3)
    return times


def _ms(t: list[float]) -> str:
    return f"{statistics.median(t):.2f} / {float(np.percentile(t, 90)):.2f}"


def _med(rows: list[dict[str, Any]], key: str) -> float:
    return statistics.median(float(r[key]) for r in rows)


def _worst(rows: list[dict[str, Any]], key: str) -> float:
    return max(abs(float(r[key])) for r in rows)


def _acc_cells(r: list[dict[str, Any]]) -> str:
    return (
        f" {_med(r, 'angle'):.3f} ({_worst(r, 'angle'):.3f}) |"
        f" {_med(r, 'offset'):.2f} ({_worst(r, 'offset'):.2f}) |"
        f" {_med(r, 'dH'):+.1f} ({_worst(r, 'dH'):.1f}) |"
        f" {_med(r, 'dc'):.1f} ({_worst(r, 'dc'):.1f}) |"
        f" {_med(r, 'da'):.1f} ({_worst(r, 'da'):.1f}) |"
    )


def run() -> str:
    """Markdown section with the figures."""
    o3d: Any = None
    try:
        import open3d

        o3d = open3d
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        o3d_note = f"Open3D {o3d.__version__}"
    except ImportError as exc:
        o3d_note = f"Open3D not installed ({exc}); run `make bench-open3d` to compare"

    results = []
    for scene in SCENES:
        shots = _shots(scene)
        ours = [_ours(s) for s in shots]
        theirs = [_open3d(s, o3d, r) for s, r in zip(shots, ours, strict=True)] if o3d else None
        for i, r in enumerate(ours):
            fns = dict(r["fns"])
            if theirs is not None:
                fns |= {"o3d": theirs[i]["best"]["fn"], "o3d_1000": theirs[i]["paper"]["fn"]}
            r["times"] = _timed(fns, REPEATS)
        results.append((scene, ours, theirs))

    lines = [
        "## Perception: segment + measure per frame, on several scenes, against Open3D",
        "",
        f"{DOUGHS_PER_SCENE} rendered 640x576 frames per scene, ~5 cm lumpy dough, 1.5 mm noise"
        " at 1 m, outliers, flying pixels, clutter; extrinsics off by 0.5° / 4 mm. Ours is"
        " `CameraPerception.measure` (frame checks + segment + measure on the pixels that can"
        " see the ROI box), compiled (`pinsa.perception.segment_kernels`, `measure_kernels`)"
        ' and its numpy reference (`reference_kernels()`); "whole frame" is the compiled path'
        " on every pixel. Every pipeline, Open3D's included, runs once in turn on the same"
        f" frame, {REPEATS} rounds a frame: ms, median / 90th percentile over the rounds of the"
        " scene's frames; ratios of the medians. One core (OMP/OpenBLAS = 1).",
        "",
        "| scene | valid points / ROI points / pixels used | ours, compiled ms |"
        " ours, numpy reference ms | speed-up | whole frame ms |"
        " Open3D best ms (iterations; crop) | Open3D 1000 it. ms |"
        f" Open3D best / compiled (>= {TARGET_X:.0f}x) | Open3D best / reference |"
        " compiled = reference | same as whole frame |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scene, ours, theirs in results:
        t = {k: [v for r in ours for v in r["times"][k]] for k in ours[0]["times"]}
        fast, ref = statistics.median(t["fast"]), statistics.median(t["ref"])
        cells = (
            f"| {scene.name} | {_med(ours, 'valid'):.0f} / {_med(ours, 'roi_points'):.0f} /"
            f" {_med(ours, 'pixels'):.0f} | {_ms(t['fast'])} | {_ms(t['ref'])} |"
            f" {ref / fast:.1f}x | {_ms(t['whole'])} |"
        )
        if theirs is None:
            cells += " skipped | skipped | - | - |"
        else:
            best = [b["best"] for b in theirs]
            its = ", ".join(f"{b['iterations']}{'' if b['reached'] else '*'}" for b in best)
            crop = statistics.mode(b["crop"] for b in best)
            o3d_best = statistics.median(t["o3d"])
            mark = "✓" if o3d_best / fast >= TARGET_X else "✗"
            cells += (
                f" {_ms(t['o3d'])} ({its}; {crop}) | {_ms(t['o3d_1000'])} |"
                f" {o3d_best / fast:.1f}x {mark} | {o3d_best / ref:.1f}x |"
            )
        cells += f" {'yes' if all(r['same_ref'] for r in ours) else 'NO'} |"
        cells += f" {'yes' if all(r['same'] for r in ours) else 'NO'} |"
        lines.append(cells)
    lines += [
        "",
        "Accuracy against the truth, median over the frames (worst in brackets):",
        "",
        "| scene | pipeline | plane normal error ° | plane offset error mm | H error mm |"
        " centroid error mm | axis error ° |",
        "|---|---|---|---|---|---|---|",
    ]
    for scene, ours, theirs in results:
        lines.append(f"| {scene.name} | ours |{_acc_cells(ours)}")
        if theirs is not None:
            lines.append(f"| | Open3D best |{_acc_cells([t['best'] for t in theirs])}")
            lines.append(f"| | Open3D 1000 it. |{_acc_cells([t['paper'] for t in theirs])}")
    all_ours = [r for _, ours, _ in results for r in ours]
    lines += [
        "",
        f"Our pixel mask (`pinsa.perception.pixels.roi_box_pixels`) takes"
        f" {_med(all_ours, 'mask_ms'):.0f} ms once per calibration. Ours is bit for bit the"
        " whole-frame result on every frame (last column), so its accuracy is today's; the"
        " dough at the ROI's edge is flagged as clipped by `roi_touched` on"
        f" {sum(r['clipped'] for _, o, _ in results[-1:] for r in o)} of {DOUGHS_PER_SCENE}"
        " frames (its footprint is cut there, hence its centroid error).",
    ]
    if o3d is not None:
        lines.append(
            f"Open3D ({o3d_note}): the best configuration's iterations per frame are the fewest"
            f" of {', '.join(map(str, O3D_SWEEP))} whose worst plane over {O3D_SEEDS} seeds"
            f" stays within {PLANE_TOL_MM} mm of ours anywhere in the ROI; * where none does"
            " (Open3D's one least-squares refit on 3 mm inliers stops short of our two), the"
            " fewest as accurate as 1000. `segment_plane` stops early once it is confident, so"
            " 1000 iterations cost little more than ~30. Open3D's rows follow the paper:"
            " dough = the RANSAC outliers, H = their highest point above the plane, centroid"
            " and axis by PCA of the raw points, so stray points and the camera's denser"
            " sampling of the near slope show in their errors."
        )
    else:
        lines.append(f"Open3D comparison skipped: {o3d_note}.")
    starts = _first_calls(_shots(SCENES[0])[0])
    lines += [
        "",
        "First scans in a fresh process, s (the station camera's first frame): the compiled"
        " path compiles its kernels or loads them from numba's cache, and probes how numpy's"
        " products round (`pinsa.perception.segment.arithmetic`) once:",
        "",
        "| process | import | first scan | second scan | numba imported |",
        "|---|---|---|---|---|",
        *(
            f"| {name} | {imp:.2f} | {first:.3f} | {second:.4f} | {'yes' if nb else 'no'} |"
            for name, (imp, first, second, nb) in starts
        ),
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_perception.py`.",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run())
