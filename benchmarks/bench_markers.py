"""Camera calibration from the two ArUco markers: accuracy of the joint vs per-marker solve, time.

Images are rendered by ``pinsa.testing.marker_scene.render_marker_scene`` (exact pinhole
homography, 4x supersampled so edges are anti-aliased, Gaussian blur, 2 grey levels of pixel
noise) from random oblique camera poses 0.8-1.2 m from the markers (``random_camera_pose``),
with the default station layout and intrinsics (640x576, f = 504 px). The ground-truth pose is
the one rendered from, so every error below is measured, not assumed. What this does not model:
lens distortion, IR speckle, uneven lighting, marker print errors and a real sensor's PSF.
"""

from __future__ import annotations

# first: one thread a process and headless MuJoCo, before numpy loads (common.py)
from common import machine

# isort: split
import time

import numpy as np

from pinsa.config import BoardConfig, StationConfig
from pinsa.errors import PerceptionError
from pinsa.geometry import invert, rotation_angle_deg
from pinsa.perception.markers import (
    calibrate,
    calibrate_from_corners,
    detect_markers,
    layout_from_corners,
)
from pinsa.station.layout import T_world_board_from_config
from pinsa.testing.marker_scene import random_camera_pose, render_marker_scene
from pinsa.types import Intrinsics

N_POSES = 50
SEED = 0
NOISE_STD = 2.0
BLUR_RANGE_PX = (0.3, 1.0)

CFG = StationConfig()
CAM = CFG.camera
K = Intrinsics(CAM.width, CAM.height, CAM.fx, CAM.fy, CAM.cx, CAM.cy)


def _views(seed: int, n: int, board: BoardConfig, blur_px: float | None = None):
    """``n`` (true T_world_camera, image) pairs; one generator for poses, blur and noise."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        T = random_camera_pose(rng, K, CFG.markers, board)
        blur = float(rng.uniform(*BLUR_RANGE_PX)) if blur_px is None else blur_px
        img = render_marker_scene(
            T, K, CFG.markers, board, rng=rng, blur_sigma_px=blur, noise_std=NOISE_STD
        )
        yield T, img


def _err(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(rotation error deg, camera position error mm)."""
    return rotation_angle_deg(T_est, T_true), float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))


def _accuracy() -> tuple[str, dict[str, np.ndarray]]:
    T_board_world = invert(T_world_board_from_config(CFG.board))
    rows: dict[str, list[tuple[float, float, float, float]]] = {}
    for T, img in _views(SEED, N_POSES, CFG.board):
        T_bc = T_board_world @ T
        for refine in (True, False):
            corners = detect_markers(img, CFG.markers.dictionary, refine_edges=refine)
            for joint in (True, False):
                cal = calibrate_from_corners(
                    corners, K, CFG.markers, CFG.board, joint=joint, verify_layout=False
                )
                key = ("joint" if joint else "per-marker") + ("" if refine else ", subpix only")
                rows.setdefault(key, []).append(
                    (*_err(cal.T_world_camera, T), *_err(cal.T_board_camera, T_bc))
                )
    res = {k: np.array(v) * [1, 1e3, 1, 1e3] for k, v in rows.items()}
    lines = [
        "| solve, corners | T_world_camera rot (deg) median / max | position (mm) median / max "
        "| T_board_camera rot (deg) median / max | position (mm) median / max |",
        "|---|---|---|---|---|",
    ]
    names = {
        "joint": "joint (8 corners), edge-refined",
        "per-marker": "per marker (4 corners each), edge-refined",
        "joint, subpix only": "joint, ArucoDetector cornerSubPix only",
        "per-marker, subpix only": "per marker, ArucoDetector cornerSubPix only",
    }
    for key, label in names.items():
        a = res[key]
        med, mx = np.median(a, axis=0), a.max(axis=0)
        lines.append(
            f"| {label} | {med[0]:.3f} / {mx[0]:.3f} | {med[1]:.2f} / {mx[1]:.2f} "
            f"| {med[2]:.3f} / {mx[2]:.3f} | {med[3]:.2f} / {mx[3]:.2f} |"
        )
    return "\n".join(lines), res


def _blur_sweep() -> str:
    lines = [
        "| blur sigma (px) | both markers found | joint position (mm) median / max "
        "| rotation (deg) median / max |",
        "|---|---|---|---|",
    ]
    for blur in (0.0, 0.5, 1.0, 1.5):
        errs, found = [], 0
        for T, img in _views(SEED + 1, 20, CFG.board, blur_px=blur):
            corners = detect_markers(img, CFG.markers.dictionary)
            found += len({CFG.markers.board.id, CFG.markers.base.id} & set(corners)) == 2
            cal = calibrate_from_corners(corners, K, CFG.markers, CFG.board, verify_layout=False)
            errs.append(_err(cal.T_world_camera, T))
        e = np.array(errs) * [1, 1e3]
        lines.append(
            f"| {blur:.1f} | {found}/20 | {np.median(e[:, 1]):.2f} / {e[:, 1].max():.2f} "
            f"| {np.median(e[:, 0]):.3f} / {e[:, 0].max():.3f} |"
        )
    return "\n".join(lines)


def _layout() -> str:
    lines = [
        "| board actually | in-plane offset found (mm) median / max | yaw found (deg) median "
        "/ max | flagged moved (10 mm / 2 deg) | calibrate refused |",
        "|---|---|---|---|---|",
    ]
    cases = [
        ("where the file says", CFG.board),
        ("slid 15 mm along x", BoardConfig(origin_world_m=(0.465, 0.0, 0.0))),
        ("slid 8 mm along y", BoardConfig(origin_world_m=(0.45, 0.008, 0.0))),
        ("turned 3 deg", BoardConfig(yaw_deg=3.0)),
    ]
    for label, board in cases:
        offs, yaws, flagged, refused = [], [], 0, 0
        for _, img in _views(SEED + 2, 20, board):
            corners = detect_markers(img, CFG.markers.dictionary)
            chk = layout_from_corners(corners, K, CFG.markers, CFG.board)
            offs.append(np.hypot(*chk.offset_m[:2]) * 1e3)
            yaws.append(abs(chk.yaw_deg))
            flagged += chk.moved
            try:
                calibrate_from_corners(corners, K, CFG.markers, CFG.board)
            except PerceptionError:
                refused += 1
        lines.append(
            f"| {label} | {np.median(offs):.1f} / {max(offs):.1f} | {np.median(yaws):.2f} / "
            f"{max(yaws):.2f} | {flagged}/20 | {refused}/20 |"
        )
    return "\n".join(lines)


def _timing(repeats: int = 30) -> str:
    views = list(_views(SEED + 3, 5, CFG.board))
    t_det, t_solve, t_all = [], [], []
    for _ in range(repeats):
        for _T, img in views:
            t0 = time.perf_counter()
            corners = detect_markers(img, CFG.markers.dictionary)
            t1 = time.perf_counter()
            calibrate_from_corners(corners, K, CFG.markers, CFG.board)
            t2 = time.perf_counter()
            calibrate(img, K, CFG.markers, CFG.board)
            t3 = time.perf_counter()
            t_det.append(t1 - t0)
            t_solve.append(t2 - t1)
            t_all.append(t3 - t2)
    ms = 1e3
    return (
        f"Time per calibration (median over {repeats} x {len(views)} images): "
        f"`calibrate` **{np.median(t_all) * ms:.1f} ms** = detection with edge refinement "
        f"{np.median(t_det) * ms:.1f} ms + solves (joint PnP and the two per-marker solves of "
        f"the layout check) {np.median(t_solve) * ms:.1f} ms."
    )


def run() -> str:
    """Markdown section: joint vs per-marker accuracy, blur sweep, layout check, time."""
    table, res = _accuracy()
    j, p = np.median(res["joint"], axis=0), np.median(res["per-marker"], axis=0)
    ratio = (
        f"Joint over per-marker, ratio of median errors: T_world_camera rotation "
        f"{p[0] / j[0]:.1f}x, position {p[1] / j[1]:.1f}x; T_board_camera rotation "
        f"{p[2] / j[2]:.1f}x, position {p[3] / j[3]:.1f}x (DESIGN.md expected ~4x). The "
        "edge refinement matters more than the joint solve: with ArucoDetector's cornerSubPix "
        "alone the joint solve is off by "
        f"{np.median(res['joint, subpix only'][:, 1]):.1f} mm (median)."
    )
    return "\n\n".join(
        [
            "## Markers: camera calibration from the two ArUco markers",
            __doc__.split("\n\n", 1)[1].strip(),
            f"Accuracy over {N_POSES} random poses (seed {SEED}, blur sigma uniform "
            f"{BLUR_RANGE_PX[0]}-{BLUR_RANGE_PX[1]} px, noise {NOISE_STD:.0f} grey levels). "
            "Per marker: `T_world_camera` from the base marker, `T_board_camera` from the board "
            "marker.",
            table,
            ratio,
            "Blur (joint solve, edge-refined corners, 20 poses per row; a pose from one marker "
            "when the other is not found):",
            _blur_sweep(),
            "Layout check (`check_layout`, 20 poses per row; `calibrate` refuses when it flags "
            "a move):",
            _layout(),
            _timing(),
            f"Machine: {machine()}. Command: `python benchmarks/bench_markers.py`.",
        ]
    )


if __name__ == "__main__":
    print(run())
