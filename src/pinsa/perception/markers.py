"""Camera extrinsics from the two ArUco markers: detection, one joint PnP solve, layout check.

The station has two square ArUco markers lying flat (paper 6; DESIGN.md 3): one on the board (pose
given in the board frame) and one beside the robot base (pose given in the world frame). With the
station layout ``T_world_board`` known from the station file, both markers' eight corners are
expressed in the world frame and the camera pose comes from a single ``cv2.solvePnP`` over all of
them. The two markers are far apart (~0.7 m), which constrains the camera pose better than the
8-10 cm of a single marker: about 2x smaller median error in ``benchmarks/bench_markers.py``.

The marker geometry and texture convention is the station layout's (``pinsa.station.layout``);
the markers' images come from ``pinsa.station.aruco``.

Example:
    >>> from pinsa.config import StationConfig
    >>> from pinsa.geometry import look_at
    >>> from pinsa.testing.marker_scene import render_marker_scene
    >>> cfg = StationConfig()
    >>> cam = cfg.camera
    >>> K = Intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
    >>> T_world_camera = look_at(cam.position_world_m, cam.target_world_m)
    >>> img = render_marker_scene(T_world_camera, K, cfg.markers, cfg.board)
    >>> cal = calibrate(img, K, cfg.markers, cfg.board)
    >>> cal.markers_seen
    (0, 1)
    >>> bool(np.abs(cal.T_world_camera[:3, 3] - T_world_camera[:3, 3]).max() < 0.005)
    True
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.errors import InputError, PerceptionError
from pinsa.geometry import apply, invert, make_transform
from pinsa.station.aruco import aruco_dictionary
from pinsa.station.layout import (
    BoardConfig,
    MarkersConfig,
    T_world_board_from_config,
    marker_corners_m,
    marker_local_corners,
    marker_transform,
    marker_world_corners,
)
from pinsa.station.lens import undistorted_pixels
from pinsa.types import Calibration, Intrinsics

log = logging.getLogger(__name__)

F64 = NDArray[np.float64]

#: Default cap on the RMS corner reprojection error of a calibration. A clean solve leaves
#: ~0.05-0.3 px; wrong intrinsics or marker sizes leave more. A moved board is NOT reliably
#: caught by this (the joint pose absorbs most of a 3 cm move, ~1-2 px): the layout check is.
MAX_REPROJECTION_PX = 2.0

_MISSING_MSG = (
    "no ArUco marker {ids} found in the calibration image; check lighting and that markers "
    "{a} and {b} are in view"
)


# --------------------------------------------------------------------------------------------
# Detection
# --------------------------------------------------------------------------------------------


def _as_gray(image: ArrayLike, where: str) -> NDArray[np.uint8]:
    if not isinstance(image, np.ndarray):
        raise InputError(f"{where}: expected a numpy image, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(
            f"{where}: expected a uint8 image, got {image.dtype}; scale an IR image to 0-255 first"
        )
    if image.ndim == 3 and image.shape[2] == 3:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    if image.ndim == 3 and image.shape[2] == 1:
        return np.ascontiguousarray(image[:, :, 0])
    if image.ndim != 2 or min(image.shape) < 16:
        raise InputError(f"{where}: expected an (H, W) or (H, W, 3) image, got {image.shape}")
    return np.ascontiguousarray(image)


def _detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    # Sub-pixel refinement of the four corners: without it the corners sit on the pixel grid
    # (errors up to ~0.5 px, several mm of camera position at 1 m).
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)


def detect_markers(
    image: NDArray[np.uint8], dictionary: str, *, refine_edges: bool = True
) -> dict[int, F64]:
    """Find ArUco markers and their sub-pixel corners in an IR or colour image.

    ``cv2.aruco.ArucoDetector`` finds and decodes the markers and refines the corners with
    ``cornerSubPix``. On a convex square corner that method is biased by ~0.3 px towards the
    inside of the black square (mean over anti-aliased, slightly blurred renders), which shrinks
    the marker and costs ~8 mm of camera position at 1 m. With ``refine_edges`` each of the four
    outer edges is then located to sub-pixel accuracy along its normal (centroid of the intensity
    gradient between the black border and the white quiet zone), a line is fitted to each edge
    and the corners are taken as the intersections of adjacent lines: median ~0.02 px, max
    ~0.04 px on the same renders. Blur rounds corners but not straight edges, so this holds up to
    ~1 px of blur; heavier blur on small (~30 px) markers degrades it (see the benchmark).

    Args:
        image: (H, W) uint8 grey/IR image or (H, W, 3) uint8 BGR image.
        dictionary: predefined dictionary name, e.g. ``"DICT_4X4_50"``.
        refine_edges: refine the corners by edge-line fitting (see above).

    Returns:
        ``{id: (4, 2) corners}`` in pixels (pixel centres at integer coordinates), ordered
        top-left, top-right, bottom-right, bottom-left of the marker image. When an id is seen
        twice (a reflection, a second print), the larger detection is kept.

    Raises:
        ConfigError: unknown dictionary.
        InputError: not a uint8 image of a supported shape.
    """
    gray = _as_gray(image, "detect_markers")
    dic = aruco_dictionary(dictionary)
    corners, ids, _rejected = _detector(dictionary).detectMarkers(gray)
    found: dict[int, F64] = {}
    if ids is None:
        return found
    cells = int(dic.markerSize) + 2
    for c, i in zip(corners, ids.ravel(), strict=True):
        pts = np.asarray(c, dtype=np.float64).reshape(4, 2)
        if refine_edges:
            pts = _refine_on_edges(gray, pts, cells)
        key = int(i)
        if key in found and _perimeter(found[key]) >= _perimeter(pts):
            continue
        found[key] = pts
    return found


def _refine_on_edges(gray: NDArray[np.uint8], corners: F64, cells: int, passes: int = 2) -> F64:
    """Corners as intersections of lines fitted to the four outer edges (see detect_markers).

    Falls back to the given corners when an edge has too little contrast or too few points (a
    partly occluded or saturated marker), or when the result moves a corner implausibly far.
    """
    img = gray.astype(np.float32)
    c = corners.copy()
    for _ in range(passes):
        lines = [_fit_edge(img, c[k], c[(k + 1) % 4], c.mean(axis=0), cells) for k in range(4)]
        if any(line is None for line in lines):
            log.debug("edge refinement: an edge has too little contrast; kept cornerSubPix")
            return corners
        new = np.empty_like(c)
        for k in range(4):
            (n1, d1), (n2, d2) = lines[(k - 1) % 4], lines[k]  # type: ignore[misc]
            A = np.array([n1, n2])
            if abs(np.linalg.det(A)) < 0.1:  # adjacent edges nearly parallel: degenerate view
                return corners
            new[k] = np.linalg.solve(A, [d1, d2])
        c = new
    moved_px = float(np.max(np.linalg.norm(c - corners, axis=1)))
    if moved_px > max(2.0, 0.1 * _perimeter(corners) / 4.0):
        log.debug("edge refinement moved a corner %.1f px; kept cornerSubPix corners", moved_px)
        return corners
    return c


def _fit_edge(
    img: NDArray[np.float32], a: F64, b: F64, centre: F64, cells: int, n_samples: int = 24
) -> tuple[F64, float] | None:
    """Line ``n . p = d`` through the sub-pixel edge points between corners ``a`` and ``b``."""
    length = float(np.linalg.norm(b - a))
    if length < 4.0:
        return None
    u = (b - a) / length
    n = np.array([-u[1], u[0]])
    if np.dot((a + b) / 2 - centre, n) < 0:
        n = -n  # n points out of the marker: the profile runs black border -> white quiet zone
    # Stay within half a cell of the edge: inside, the black border is one cell wide (beyond it
    # lie the data bits); outside, the quiet zone is at least one cell wide.
    r = float(np.clip(0.5 * length / cells, 1.5, 6.0))
    d = np.arange(-r, r + 1e-9, 0.125)
    t = np.linspace(0.12, 0.88, n_samples)  # clear of the corners, which blur rounds off
    base = a + np.outer(t, b - a)
    pts = base[:, None, :] + d[None, :, None] * n
    prof = cv2.remap(
        img,
        pts[..., 0].astype(np.float32),
        pts[..., 1].astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    ).astype(np.float64)
    q = max(1, len(d) // 5)
    lo, hi = prof[:, :q].mean(axis=1), prof[:, -q:].mean(axis=1)
    # Edge = centroid of the rising intensity gradient along the normal. For an area-sampled
    # step this is exact whatever the sub-pixel phase (a mid-level crossing of the interpolated
    # profile is off by up to ~0.08 px on sharp edges), and symmetric blur does not move it.
    g = np.clip(np.diff(prof, axis=1), 0.0, None)
    g_sum = g.sum(axis=1)
    ok = (hi - lo > 15.0) & (g_sum > 0)  # low contrast: occluded, shadowed or saturated edge
    if ok.sum() < 6:
        return None
    rows = np.nonzero(ok)[0]
    off = (g[rows] @ ((d[:-1] + d[1:]) / 2)) / g_sum[rows]
    e = base[rows] + off[:, None] * n
    m = e.mean(axis=0)
    normal = n
    for _ in range(3):  # total least squares, then drop outliers (a speck, a finger) and refit
        m = e.mean(axis=0)
        normal = np.linalg.svd(e - m)[2][1]
        res = (e - m) @ normal
        keep = np.abs(res) <= max(3.0 * 1.4826 * float(np.median(np.abs(res))), 0.3)
        if keep.all() or keep.sum() < 6:
            break
        e = e[keep]
    return normal, float(normal @ m)


def _perimeter(pts: F64) -> float:
    return float(np.linalg.norm(pts - np.roll(pts, 1, axis=0), axis=1).sum())


# --------------------------------------------------------------------------------------------
# Pose
# --------------------------------------------------------------------------------------------


def _rms(obj: ArrayLike, img: ArrayLike, rvec: ArrayLike, tvec: ArrayLike, K: ArrayLike) -> float:
    proj, _ = cv2.projectPoints(
        np.asarray(obj, dtype=np.float64),
        np.asarray(rvec, dtype=np.float64),
        np.asarray(tvec, dtype=np.float64),
        np.asarray(K, dtype=np.float64),
        None,
    )
    d = proj.reshape(-1, 2) - np.asarray(img, dtype=np.float64)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def _to_T(rvec: ArrayLike, tvec: ArrayLike) -> F64:
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    return make_transform(R, np.asarray(tvec, dtype=float).ravel())


def solve_pose(
    object_points_m: ArrayLike, image_points_px: ArrayLike, intrinsics: Intrinsics
) -> tuple[F64, float]:
    """Camera pose from 3D-2D correspondences: a global initial solve, then Levenberg-Marquardt.

    Initial guesses come from SQPnP (any point layout) and, for four coplanar points such as one
    marker's corners, from both IPPE solutions (a lone small marker has a two-fold tilt ambiguity).
    Each guess is refined by ``cv2.solvePnPRefineLM`` and the one with the lowest reprojection
    error is kept.

    Args:
        object_points_m: (N, 3) points in some frame ``obj``, N >= 4.
        image_points_px: (N, 2) their pixel positions on the ideal pinhole image (``calibrate``
            undistorts what it detects first).
        intrinsics: the image's pinhole intrinsics.

    Returns:
        ``(T_camera_obj, rms_px)``: the transform from ``obj`` to the camera frame and the RMS
        reprojection error of the points.

    Raises:
        InputError: shapes do not match or fewer than 4 points.
        PerceptionError: no solution puts the points in front of the camera.
    """
    obj = np.ascontiguousarray(object_points_m, dtype=np.float64).reshape(-1, 3)
    img = np.ascontiguousarray(image_points_px, dtype=np.float64).reshape(-1, 2)
    if obj.shape[0] != img.shape[0] or obj.shape[0] < 4:
        raise InputError(
            f"solve_pose: need >= 4 matching points, got {obj.shape[0]} 3D and {img.shape[0]} 2D"
        )
    K = intrinsics.K
    guesses: list[tuple[Any, Any]] = []
    ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_SQPNP)
    if ok:
        guesses += list(zip(rvecs, tvecs, strict=True))
    centred = obj - obj.mean(axis=0)
    planar = np.linalg.svd(centred, compute_uv=False)[-1] < 1e-9 * max(1.0, np.abs(obj).max())
    if planar:
        ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
        if ok:
            guesses += list(zip(rvecs, tvecs, strict=True))
    best: tuple[float, F64] | None = None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    for r0, t0 in guesses:
        r, t = cv2.solvePnPRefineLM(obj, img, K, None, r0.copy(), t0.copy(), criteria=crit)
        T = _to_T(r, t)
        if np.any(apply(T, obj)[:, 2] <= 0):
            continue
        err = _rms(obj, img, r, t, K)
        if best is None or err < best[0]:
            best = (err, T)
    if best is None:
        raise PerceptionError(
            "solve_pose: no camera pose puts the markers in front of the camera; "
            "check the intrinsics and the marker layout"
        )
    return best[1], best[0]


def _check_image(image: NDArray[np.uint8], intrinsics: Intrinsics, where: str) -> None:
    gray = _as_gray(image, where)
    if gray.shape != (intrinsics.height, intrinsics.width):
        raise InputError(
            f"{where}: image is {gray.shape[1]}x{gray.shape[0]} but the intrinsics are for "
            f"{intrinsics.width}x{intrinsics.height}; pass the image the intrinsics belong to"
        )


@dataclass(frozen=True, eq=False)
class LayoutCheck:
    """Whether the board still lies where the station file says, from per-marker solves.

    Attributes:
        T_world_board_measured: the board pose in the world measured from the two markers solved
            separately (base marker -> camera in world, board marker -> board in camera).
        offset_m: measured minus configured board origin, world frame (x, y, z).
        yaw_deg: measured minus configured board yaw about world z.
        tilt_deg: angle between the measured and configured board normals (single small
            markers estimate tilt poorly, so this is reported but not used for ``moved``).
        joint_reprojection_px: per marker id, the RMS reprojection error of the joint solve over
            the configured layout. A moved board raises it, but only to ~1-2 px for a 3 cm
            shift because the joint pose absorbs much of the move, so it is no reliable alarm.
        moved: the in-plane offset or the yaw exceeds the tolerances.
        message: one line for the operator.
    """

    T_world_board_measured: F64
    offset_m: tuple[float, float, float]
    yaw_deg: float
    tilt_deg: float
    joint_reprojection_px: dict[int, float]
    moved: bool
    message: str


#: Default layout tolerances: an in-plane board offset and a yaw beyond these mean "moved". The
#: per-marker solves behind the check err by ~1-2 mm and ~0.1 deg at 1 m on clean renders
#: (benchmarks/bench_markers.py); a real IR image is noisier, so the margin is wide.
LAYOUT_TOLERANCE_M = 0.01
LAYOUT_TOLERANCE_DEG = 2.0


def _missing_error(markers: MarkersConfig, missing: list[int], suffix: str = "") -> PerceptionError:
    return PerceptionError(
        _MISSING_MSG.format(
            ids=" or ".join(map(str, missing)), a=markers.board.id, b=markers.base.id
        )
        + suffix
    )


def layout_from_corners(
    corners: dict[int, F64],
    intrinsics: Intrinsics,
    markers: MarkersConfig,
    board: BoardConfig,
    *,
    tolerance_m: float = LAYOUT_TOLERANCE_M,
    tolerance_deg: float = LAYOUT_TOLERANCE_DEG,
) -> LayoutCheck:
    """Compare the board pose implied by per-marker solves with the configured layout.

    Args:
        corners: ``{id: (4, 2)}`` as returned by ``detect_markers``; both markers are needed.
        intrinsics: the image's intrinsics.
        markers: the two markers' ids, sizes and poses.
        board: the configured station layout.
        tolerance_m: largest in-plane (xy) offset of the board origin still taken as "not moved".
        tolerance_deg: largest yaw difference still taken as "not moved".

    Returns:
        The comparison (see ``LayoutCheck``).

    Raises:
        PerceptionError: a marker is missing, or no valid pose.
    """
    missing = [m.id for m in (markers.board, markers.base) if m.id not in corners]
    if missing:
        raise _missing_error(markers, missing, " (the layout check needs both)")
    T_cam_boardmarker, _ = solve_pose(
        marker_local_corners(markers.board.size_m), corners[markers.board.id], intrinsics
    )
    T_cam_world, _ = solve_pose(
        marker_corners_m(markers.base), corners[markers.base.id], intrinsics
    )
    T_boardmarker_board = invert(marker_transform(markers.board))
    T_world_board = invert(T_cam_world) @ T_cam_boardmarker @ T_boardmarker_board
    T_cfg = T_world_board_from_config(board)
    offset = T_world_board[:3, 3] - T_cfg[:3, 3]
    x_meas = T_world_board[:3, 0]
    yaw = float(np.degrees(np.arctan2(x_meas[1], x_meas[0]))) - board.yaw_deg
    yaw = (yaw + 180.0) % 360.0 - 180.0
    tilt = float(np.degrees(np.arccos(np.clip(T_world_board[2, 2], -1.0, 1.0))))

    world = marker_world_corners(markers, T_cfg)
    ids = (markers.board.id, markers.base.id)
    T_cam_world_joint, _ = solve_pose(
        np.vstack([world[i] for i in ids]), np.vstack([corners[i] for i in ids]), intrinsics
    )
    r, _ = cv2.Rodrigues(T_cam_world_joint[:3, :3])
    t = T_cam_world_joint[:3, 3]
    per_marker = {i: _rms(world[i], corners[i], r, t, intrinsics.K) for i in ids}

    xy = float(np.hypot(offset[0], offset[1]))
    moved = xy > tolerance_m or abs(yaw) > tolerance_deg
    what = "has MOVED from" if moved else "matches"
    message = (
        f"board {what} its station-file layout: offset ({offset[0] * 1e3:+.1f}, "
        f"{offset[1] * 1e3:+.1f}) mm, yaw {yaw:+.2f} deg (tolerance {tolerance_m * 1e3:.0f} mm, "
        f"{tolerance_deg:.1f} deg)"
    )
    if moved:
        message += "; put the board back or update [board] origin_world_m / yaw_deg"
    return LayoutCheck(
        T_world_board_measured=T_world_board,
        offset_m=(float(offset[0]), float(offset[1]), float(offset[2])),
        yaw_deg=yaw,
        tilt_deg=tilt,
        joint_reprojection_px=per_marker,
        moved=moved,
        message=message,
    )


def calibrate_from_corners(
    corners: dict[int, F64],
    intrinsics: Intrinsics,
    markers: MarkersConfig,
    board: BoardConfig,
    *,
    joint: bool = True,
    verify_layout: bool = True,
    max_reprojection_px: float = MAX_REPROJECTION_PX,
) -> Calibration:
    """Camera extrinsics from already detected marker corners (see ``calibrate``).

    Args:
        corners: ``{id: (4, 2)}`` as returned by ``detect_markers``; other ids are ignored.
        intrinsics: the image's intrinsics.
        markers: the two markers' ids, sizes and poses.
        board: the station layout (``origin_world_m``, ``yaw_deg``).
        joint: True solves one PnP over both markers' corners; False solves each marker alone
            and takes each transform from the marker in its own frame (``T_board_camera`` from the
            board marker, ``T_world_camera`` from the base marker), as a per-marker baseline.
        verify_layout: when both markers are seen, check with ``layout_from_corners`` (default
            tolerances) that the board is where the station file says, and raise if not.
        max_reprojection_px: larger RMS reprojection errors raise.

    Returns:
        The calibration; ``markers_seen`` lists the ids used, sorted.

    Raises:
        PerceptionError: neither marker detected, no valid pose, a moved board, or an RMS
            reprojection error above ``max_reprojection_px``.
    """
    T_world_board = T_world_board_from_config(board)
    T_board_world = invert(T_world_board)
    world = marker_world_corners(markers, T_world_board)
    ids = sorted(i for i in world if i in corners)
    if not ids:
        raise _missing_error(markers, [markers.board.id, markers.base.id])
    if len(ids) == 1:
        log.warning(
            "calibration from marker %d alone (marker %d not found): less accurate",
            ids[0],
            markers.base.id if ids[0] == markers.board.id else markers.board.id,
        )
    elif verify_layout:
        check = layout_from_corners(corners, intrinsics, markers, board)
        if check.moved:
            raise PerceptionError(f"calibration refused: {check.message}")
    if joint or len(ids) == 1:
        obj = np.vstack([world[i] for i in ids])
        img = np.vstack([corners[i] for i in ids])
        T_camera_world, rms = solve_pose(obj, img, intrinsics)
        T_world_camera = invert(T_camera_world)
        T_board_camera = T_board_world @ T_world_camera
    else:
        T_cam_b, rms_b = solve_pose(
            marker_corners_m(markers.board), corners[markers.board.id], intrinsics
        )
        T_cam_w, rms_w = solve_pose(
            marker_corners_m(markers.base), corners[markers.base.id], intrinsics
        )
        T_board_camera = invert(T_cam_b)
        T_world_camera = invert(T_cam_w)
        rms = float(np.sqrt((rms_b**2 + rms_w**2) / 2.0))
    if rms > max_reprojection_px:
        raise PerceptionError(
            f"calibration: marker corners reproject with {rms:.2f} px RMS (limit "
            f"{max_reprojection_px:.2f} px); check [markers] size_m and the camera intrinsics"
        )
    return Calibration(
        T_board_camera=T_board_camera,
        T_world_camera=T_world_camera,
        reprojection_px=rms,
        markers_seen=tuple(ids),
    )


def calibrate(
    image: NDArray[np.uint8],
    intrinsics: Intrinsics,
    markers: MarkersConfig,
    board: BoardConfig,
    *,
    verify_layout: bool = True,
    max_reprojection_px: float = MAX_REPROJECTION_PX,
) -> Calibration:
    """Camera pose in the world and board frames from one image of the two markers.

    Both markers are detected and one PnP is solved over all eight corners, the board marker's
    corners mapped into the world frame through the configured layout ``T_world_board``. Then
    ``T_board_camera = inv(T_world_board) @ T_world_camera``. The joint solve trusts the layout,
    so first each marker is solved alone and the board pose they imply is compared with it
    (``check_layout``); a board moved by more than 1 cm or 2 deg is refused rather than
    calibrated wrongly. If only one marker is found the pose comes from it alone (logged as a
    warning; ``markers_seen`` has one id; the layout cannot be checked) and is less accurate.

    Args:
        image: the camera's IR/colour image, uint8, size matching ``intrinsics``.
        intrinsics: the image's pinhole intrinsics.
        markers: dictionary and the two markers' ids, sizes and poses.
        board: the station layout (``origin_world_m``, ``yaw_deg``).
        verify_layout: refuse a board that has moved from its layout (see above).
        max_reprojection_px: larger RMS reprojection errors raise (a wrong marker size or
            wrong intrinsics).

    Returns:
        ``Calibration`` with both transforms, the RMS reprojection error and the ids used.

    Raises:
        ConfigError: unknown dictionary.
        InputError: a malformed image or one whose size does not match the intrinsics.
        PerceptionError: no marker found, a moved board, or corners that fit no pose.
    """
    _check_image(image, intrinsics, "calibrate")
    corners, pinhole = _undistorted(detect_markers(image, markers.dictionary), intrinsics)
    return calibrate_from_corners(
        corners,
        pinhole,
        markers,
        board,
        verify_layout=verify_layout,
        max_reprojection_px=max_reprojection_px,
    )


def _undistorted(
    corners: dict[int, F64], intrinsics: Intrinsics
) -> tuple[dict[int, F64], Intrinsics]:
    """Corners found in a distorted image moved to the ideal pinhole image, and its intrinsics.

    The pose solvers are pinhole; a real lens (the Kinect's) is undistorted here, once.
    """
    if not intrinsics.distorted:
        return corners, intrinsics
    pinhole = Intrinsics(
        intrinsics.width,
        intrinsics.height,
        intrinsics.fx,
        intrinsics.fy,
        intrinsics.cx,
        intrinsics.cy,
    )
    return {i: undistorted_pixels(intrinsics, c) for i, c in corners.items()}, pinhole


def check_layout(
    image: NDArray[np.uint8],
    intrinsics: Intrinsics,
    markers: MarkersConfig,
    board: BoardConfig,
    *,
    tolerance_m: float = LAYOUT_TOLERANCE_M,
    tolerance_deg: float = LAYOUT_TOLERANCE_DEG,
) -> LayoutCheck:
    """Solve each marker alone and compare the implied board pose with the configured layout.

    Use it after moving things on the station, or when ``calibrate`` refuses a moved board: it
    says how far, and which way, the board has moved, so it can be put back or the station file
    fixed. The check is in-plane (xy offset and yaw): a board slides and turns on the table.

    Args:
        image: the camera's IR/colour image, uint8, size matching ``intrinsics``.
        intrinsics: the image's pinhole intrinsics.
        markers: dictionary and the two markers' ids, sizes and poses.
        board: the configured station layout.
        tolerance_m: largest in-plane (xy) offset of the board origin still taken as "not moved".
        tolerance_deg: largest yaw difference still taken as "not moved".

    Returns:
        The comparison; ``moved`` flags a board that is not where the file says.

    Raises:
        PerceptionError: either marker is missing (both are needed to compare).
        InputError, ConfigError: as for ``calibrate``.
    """
    _check_image(image, intrinsics, "check_layout")
    corners, pinhole = _undistorted(detect_markers(image, markers.dictionary), intrinsics)
    return layout_from_corners(
        corners,
        pinhole,
        markers,
        board,
        tolerance_m=tolerance_m,
        tolerance_deg=tolerance_deg,
    )
