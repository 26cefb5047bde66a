"""Board pose from the two ArUco markers, checked on images rendered from known camera poses."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest

from pinsa.config import BoardConfig, MarkerConfig, MarkersConfig, StationConfig
from pinsa.errors import ConfigError, InputError, PerceptionError
from pinsa.geometry import apply, invert, look_at, rotation_angle_deg
from pinsa.perception.markers import (
    calibrate,
    check_layout,
    detect_markers,
    solve_pose,
)
from pinsa.station.aruco import aruco_dictionary, dictionary_names, marker_image
from pinsa.station.layout import T_world_board_from_config, marker_corners_m
from pinsa.testing.marker_scene import random_camera_pose, render_marker_scene
from pinsa.types import Intrinsics

CFG = StationConfig()
CAM = CFG.camera
K = Intrinsics(CAM.width, CAM.height, CAM.fx, CAM.fy, CAM.cx, CAM.cy)

# A second, deliberately non-trivial layout: rotated board, rotated markers, other ids.
ODD_BOARD = BoardConfig(origin_world_m=(0.50, 0.06, 0.0), yaw_deg=15.0)
ODD_MARKERS = MarkersConfig(
    dictionary="DICT_5X5_100",
    board=MarkerConfig(id=7, size_m=0.09, center_m=(0.20, 0.12, 0.0), yaw_deg=30.0),
    base=MarkerConfig(id=42, size_m=0.10, center_m=(0.12, -0.30, 0.0), yaw_deg=-20.0),
)
LAYOUTS = {"default": (CFG.markers, CFG.board), "odd": (ODD_MARKERS, ODD_BOARD)}


def errors(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """Rotation error (deg) and camera-position error (m)."""
    return rotation_angle_deg(T_est, T_true), float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))


def project(T_world_camera: np.ndarray, pts_world: np.ndarray) -> np.ndarray:
    p = apply(invert(T_world_camera), pts_world) @ K.K.T
    return p[:, :2] / p[:, 2:3]


def scene(seed: int, markers: MarkersConfig, board: BoardConfig, **kw):
    rng = np.random.default_rng(seed)
    T = random_camera_pose(rng, K, markers, board)
    blur = float(rng.uniform(0.3, 1.0))
    img = render_marker_scene(
        T, K, markers, board, rng=rng, blur_sigma_px=blur, noise_std=2.0, **kw
    )
    return T, img


# ---------------------------------------------------------------------------------------------
# Marker images and geometry
# ---------------------------------------------------------------------------------------------


def test_marker_image_has_white_quiet_zone_and_detects_in_opencv_corner_order():
    img = marker_image("DICT_4X4_50", 3, 60)
    q = 10  # one cell of a 6-cell (4 bits + 2 border) marker
    assert img.shape == (80, 80) and img.dtype == np.uint8
    assert (img[:q] == 255).all() and (img[-q:] == 255).all()
    assert (img[:, :q] == 255).all() and (img[:, -q:] == 255).all()
    assert (img[q, q : q + 60] == 0).all()  # the black border starts right inside the quiet zone

    canvas = np.full((200, 240), 128, np.uint8)
    y0, x0 = 50, 90
    canvas[y0 : y0 + 80, x0 : x0 + 80] = img
    found = detect_markers(canvas, "DICT_4X4_50")
    assert set(found) == {3}
    # Black square spans pixels [x0+q, x0+q+60): its outer corners sit half a pixel outside.
    a, b = x0 + q - 0.5, x0 + q + 60 - 0.5
    c, d = y0 + q - 0.5, y0 + q + 60 - 0.5
    expected = np.array([[a, c], [b, c], [b, d], [a, d]])  # TL, TR, BR, BL
    np.testing.assert_allclose(found[3], expected, atol=0.1)


def test_marker_image_custom_quiet_zone_and_bad_arguments():
    assert marker_image("DICT_4X4_50", 0, 48, quiet_zone_px=0).shape == (48, 48)
    assert marker_image("DICT_6X6_250", 249, 80, quiet_zone_px=5).shape == (90, 90)
    with pytest.raises(ConfigError, match="not in DICT_4X4_50"):
        marker_image("DICT_4X4_50", 50, 60)
    with pytest.raises(InputError, match="pixels"):
        marker_image("DICT_4X4_50", 0, 4)
    with pytest.raises(InputError, match="quiet_zone_px"):
        marker_image("DICT_4X4_50", 0, 60, quiet_zone_px=-1)


def test_unknown_dictionary_names_the_known_ones():
    assert "DICT_4X4_50" in dictionary_names()
    with pytest.raises(ConfigError, match="DICT_4X4_50") as exc:
        aruco_dictionary("DICT_4X4_5O")
    assert "DICT_4X4_5O" in str(exc.value) and "known names" in str(exc.value)
    bad = MarkersConfig(dictionary="ARUCO_4x4")
    img = np.zeros((K.height, K.width), np.uint8)
    with pytest.raises(ConfigError, match="known names"):
        calibrate(img, K, bad, CFG.board)


def test_marker_corners_follow_detector_order_and_yaw():
    m = MarkerConfig(id=0, size_m=0.10, center_m=(1.0, 2.0, 0.5), yaw_deg=0.0)
    c = marker_corners_m(m)
    np.testing.assert_allclose(c.mean(axis=0), m.center_m)
    np.testing.assert_allclose(c[1] - c[0], [0.1, 0.0, 0.0], atol=1e-12)  # TL -> TR along +x
    np.testing.assert_allclose(c[0] - c[3], [0.0, 0.1, 0.0], atol=1e-12)  # BL -> TL along +y
    rotated = marker_corners_m(MarkerConfig(id=0, size_m=0.10, center_m=(0, 0, 0), yaw_deg=90.0))
    np.testing.assert_allclose(rotated[1] - rotated[0], [0.0, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(rotated[0], [-0.05, -0.05, 0.0], atol=1e-12)


def test_T_world_board_from_config_maps_board_axes():
    T = T_world_board_from_config(BoardConfig(origin_world_m=(0.4, 0.1, 0.02), yaw_deg=90.0))
    np.testing.assert_allclose(apply(T, [1.0, 0.0, 0.0]), [0.4, 1.1, 0.02], atol=1e-12)
    np.testing.assert_allclose(apply(T, [0.0, 0.0, 0.0]), [0.4, 0.1, 0.02], atol=1e-12)


def test_rendered_marker_reads_unmirrored_from_above_with_x_right_y_up():
    """The texture convention: image +u along marker +x, image up along marker +y."""
    m = MarkerConfig(id=5, size_m=0.10, center_m=(0.0, 0.0, 0.0), yaw_deg=0.0)
    markers = MarkersConfig(board=m, base=MarkerConfig(id=6, size_m=0.1, center_m=(0.1, -0.32, 0)))
    board = BoardConfig(origin_world_m=(0.45, 0.0, 0.0))
    centre = apply(T_world_board_from_config(board), m.center_m)
    # Straight down, image up = world +y, so image right = world +x.
    T = look_at(centre + np.array([0.0, 0.0, 0.5]), centre, up=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(T[:3, 0], [1, 0, 0], atol=1e-12)
    img = render_marker_scene(T, K, markers, board, hidden={6})
    uv = project(T, apply(T_world_board_from_config(board), marker_corners_m(m)))
    np.testing.assert_allclose(uv[0], uv.min(axis=0), atol=1e-6)  # TL corner is top-left
    x0, y0 = np.ceil(uv.min(axis=0)).astype(int)
    x1, y1 = np.floor(uv.max(axis=0)).astype(int)
    crop = img[y0:y1, x0:x1].astype(float)
    ref = marker_image("DICT_4X4_50", 5, 600, quiet_zone_px=0).astype(float)
    ref = cv2.resize(ref, crop.shape[::-1], interpolation=cv2.INTER_AREA)

    def corr(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.corrcoef(a.ravel(), b.ravel())[0, 1])

    assert corr(crop, ref) > 0.95
    assert corr(crop, ref[:, ::-1]) < 0.6 and corr(crop, ref[::-1]) < 0.6
    assert set(detect_markers(img, "DICT_4X4_50")) == {5}


# ---------------------------------------------------------------------------------------------
# Detection
# ---------------------------------------------------------------------------------------------


def test_edge_refinement_removes_the_corner_bias():
    T, img = scene(11, CFG.markers, CFG.board)
    world = {
        CFG.markers.board.id: apply(
            T_world_board_from_config(CFG.board), marker_corners_m(CFG.markers.board)
        ),
        CFG.markers.base.id: marker_corners_m(CFG.markers.base),
    }
    for refine, limit in ((True, 0.12), (False, 1.0)):
        found = detect_markers(img, CFG.markers.dictionary, refine_edges=refine)
        err = [np.linalg.norm(found[i] - project(T, world[i]), axis=1).mean() for i in world]
        assert max(err) < limit
        if refine:
            refined_err = max(err)
        else:
            assert max(err) > 2 * refined_err  # cornerSubPix alone is biased


def test_detect_markers_accepts_bgr_and_rejects_bad_images():
    _, img = scene(2, CFG.markers, CFG.board)
    gray = detect_markers(img, CFG.markers.dictionary)
    bgr = detect_markers(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), CFG.markers.dictionary)
    assert set(gray) == set(bgr) == {0, 1}
    np.testing.assert_allclose(gray[0], bgr[0], atol=1e-6)
    with pytest.raises(InputError, match="uint8"):
        detect_markers(img.astype(np.float32), CFG.markers.dictionary)
    with pytest.raises(InputError, match="image"):
        detect_markers(img[0], CFG.markers.dictionary)
    with pytest.raises(InputError, match="numpy"):
        detect_markers([[0, 1]], CFG.markers.dictionary)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="intrinsics"):
        calibrate(img[:, :600], K, CFG.markers, CFG.board)


def test_duplicate_id_keeps_the_larger_detection():
    canvas = np.full((300, 400), 128, np.uint8)
    canvas[20:100, 20:100] = marker_image("DICT_4X4_50", 2, 60)
    canvas[120:280, 200:360] = marker_image("DICT_4X4_50", 2, 120)
    found = detect_markers(canvas, "DICT_4X4_50")
    assert np.ptp(found[2][:, 0]) == pytest.approx(120, abs=0.5)


def test_no_marker_in_a_blank_image():
    assert detect_markers(np.full((100, 100), 90, np.uint8), "DICT_4X4_50") == {}


# ---------------------------------------------------------------------------------------------
# Calibration
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_calibrate_recovers_known_poses(layout, seed):
    markers, board = LAYOUTS[layout]
    T_world_camera, img = scene(100 + seed, markers, board)
    cal = calibrate(img, K, markers, board)
    assert cal.markers_seen == tuple(sorted((markers.board.id, markers.base.id)))
    assert cal.reprojection_px < 0.5
    T_board_camera = invert(T_world_board_from_config(board)) @ T_world_camera
    for est, true in ((cal.T_world_camera, T_world_camera), (cal.T_board_camera, T_board_camera)):
        rot_deg, pos_m = errors(est, true)
        assert rot_deg < 1.0
        assert pos_m < 0.005
    # The board frame really is the board: its origin seen through the calibration.
    origin_cam = apply(invert(T_board_camera), [0.0, 0.0, 0.0])
    assert np.linalg.norm(apply(cal.T_board_camera, origin_cam)) < 0.005


def test_calibrate_at_the_default_station_camera():
    T = look_at(CAM.position_world_m, CAM.target_world_m)
    img = render_marker_scene(T, K, CFG.markers, CFG.board, blur_sigma_px=0.7)
    cal = calibrate(img, K, CFG.markers, CFG.board)
    rot_deg, pos_m = errors(cal.T_world_camera, T)
    assert rot_deg < 0.2 and pos_m < 0.002


@pytest.mark.parametrize("hide", ["board", "base"])
def test_one_marker_hidden_still_gives_a_pose_and_says_so(hide, caplog):
    markers, board = CFG.markers, CFG.board
    hidden_id = getattr(markers, hide).id
    kept_id = markers.base.id if hide == "board" else markers.board.id
    T, img = scene(7, markers, board, hidden={hidden_id})
    with caplog.at_level(logging.WARNING, logger="pinsa.perception.markers"):
        cal = calibrate(img, K, markers, board)
    assert cal.markers_seen == (kept_id,)
    assert f"marker {kept_id} alone" in caplog.text
    rot_deg, pos_m = errors(cal.T_world_camera, T)
    assert rot_deg < 1.0 and pos_m < 0.015  # one 8-10 cm marker: looser than the joint solve


def test_both_markers_hidden_raises():
    _, img = scene(7, CFG.markers, CFG.board, hidden={0, 1})
    with pytest.raises(
        PerceptionError, match=r"no ArUco marker 0 or 1 found in the calibration image"
    ):
        calibrate(img, K, CFG.markers, CFG.board)


def test_markers_of_other_ids_are_ignored():
    others = MarkersConfig(
        board=MarkerConfig(id=20, size_m=0.08, center_m=(0.25, 0.0, 0.0)),
        base=MarkerConfig(id=21, size_m=0.10, center_m=(0.10, -0.32, 0.0)),
    )
    _, img = scene(3, others, CFG.board)
    with pytest.raises(PerceptionError, match="markers 0 and 1 are in view"):
        calibrate(img, K, CFG.markers, CFG.board)


def test_moved_board_is_refused_by_calibrate_and_measured_by_check_layout():
    shifted = BoardConfig(origin_world_m=(0.48, -0.02, 0.0))  # board slid 3 cm, -2 cm
    T, img = scene(5, CFG.markers, shifted)
    with pytest.raises(PerceptionError, match="calibration refused: board has MOVED"):
        calibrate(img, K, CFG.markers, CFG.board)
    check = check_layout(img, K, CFG.markers, CFG.board)
    assert check.moved
    np.testing.assert_allclose(check.offset_m[:2], [0.03, -0.02], atol=0.006)
    # The joint solve alone absorbs much of the move: small residual, camera pose cm off. This is
    # why calibrate checks the layout instead of trusting the reprojection error.
    blind = calibrate(img, K, CFG.markers, CFG.board, verify_layout=False)
    assert blind.reprojection_px < 2.0
    assert errors(blind.T_world_camera, T)[1] > 0.02
    # Against its true layout the same image checks out and calibrates.
    ok = check_layout(img, K, CFG.markers, shifted)
    assert not ok.moved and np.hypot(*ok.offset_m[:2]) < 0.006 and abs(ok.yaw_deg) < 1.0
    assert max(ok.joint_reprojection_px.values()) < 0.5
    assert "matches" in ok.message
    assert errors(calibrate(img, K, CFG.markers, shifted).T_world_camera, T)[1] < 0.005


def test_wrong_intrinsics_fail_the_reprojection_limit():
    _, img = scene(6, CFG.markers, CFG.board)
    wrong = Intrinsics(K.width, K.height, K.fx, K.fy * 1.15, K.cx, K.cy)  # non-square pixels
    with pytest.raises(PerceptionError, match="px RMS"):
        calibrate(img, wrong, CFG.markers, CFG.board, verify_layout=False, max_reprojection_px=0.5)


def test_rotated_board_is_flagged_by_yaw():
    turned = BoardConfig(yaw_deg=5.0)
    _, img = scene(8, CFG.markers, turned)
    check = check_layout(img, K, CFG.markers, CFG.board, tolerance_m=0.05)
    assert check.moved and check.yaw_deg == pytest.approx(5.0, abs=1.0)


def test_check_layout_needs_both_markers():
    _, img = scene(9, CFG.markers, CFG.board, hidden={1})
    with pytest.raises(PerceptionError, match="layout check needs both"):
        check_layout(img, K, CFG.markers, CFG.board)


def test_solve_pose_rejects_mismatched_points():
    with pytest.raises(InputError, match=">= 4 matching points"):
        solve_pose(np.zeros((4, 3)), np.zeros((3, 2)), K)
