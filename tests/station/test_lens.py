"""The lens model: rays through the Azure Kinect's distorted depth lens, markers seen through it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pinsa.config import StationConfig
from pinsa.geometry import invert
from pinsa.perception.markers import calibrate
from pinsa.perception.pipeline import CameraPerception
from pinsa.station.layout import T_world_board_from_config, nominal_T_world_camera
from pinsa.station.lens import cloud_from_depth, pixel_rays, project, undistorted_pixels
from pinsa.testing.marker_scene import render_marker_scene
from pinsa.types import Calibration, Frame, Intrinsics

#: One Azure Kinect DK's depth calibration (NFOV unbinned), as the device reports it.
KINECT = Intrinsics(
    640, 576, 504.6, 504.7, 332.8, 348.8,
    (0.548, -0.021, 0.0, 0.0, -0.0027, 0.890, 0.086, -0.0139),
)  # fmt: skip
PINHOLE = Intrinsics(640, 576, 504.6, 504.7, 332.8, 348.8)


def _grid(k: Intrinsics) -> np.ndarray:
    u, v = np.meshgrid(np.arange(k.width), np.arange(k.height))
    return np.column_stack([u.ravel(), v.ravel()]).astype(float)


def test_every_pixel_s_ray_projects_back_onto_that_pixel():
    rays = pixel_rays(KINECT).reshape(-1, 3).astype(np.float64)
    assert np.abs(project(KINECT, rays) - _grid(KINECT)).max() < 1e-3


def test_a_pinhole_ray_is_tens_of_millimetres_off_at_the_edges_of_the_kinect_image():
    depth = np.full((576, 640), 1.0, np.float32)
    off = np.linalg.norm(cloud_from_depth(depth, KINECT) - cloud_from_depth(depth, PINHOLE), axis=2)
    assert off[288, 332] < 0.001  # the image centre agrees
    assert off[0, 0] > 0.1 and np.median(off[:, 0]) > 0.02  # the edges do not


def test_the_ray_table_is_built_once_and_cannot_be_written():
    assert pixel_rays(KINECT) is pixel_rays(KINECT)
    with pytest.raises(ValueError):
        pixel_rays(KINECT)[0, 0, 0] = 1.0


def _distort(image: np.ndarray, k: Intrinsics) -> np.ndarray:
    """What the distorted lens sees of a scene rendered through the ideal pinhole ``k``."""
    src = undistorted_pixels(k, _grid(k)).astype(np.float32)
    map_x = src[:, 0].reshape(k.height, k.width)
    map_y = src[:, 1].reshape(k.height, k.width)
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderValue=0)


def test_markers_seen_through_the_distorted_lens_give_the_true_pose_only_when_undistorted():
    cfg = StationConfig()
    T_world_camera = nominal_T_world_camera(cfg.camera)
    image = _distort(render_marker_scene(T_world_camera, PINHOLE, cfg.markers, cfg.board), KINECT)
    cal = calibrate(image, KINECT, cfg.markers, cfg.board)
    true_T_board_camera = invert(T_world_board_from_config(cfg.board)) @ T_world_camera
    error_m = np.abs(cal.T_board_camera[:3, 3] - true_T_board_camera[:3, 3]).max()
    assert cal.markers_seen == (0, 1) and error_m < 0.003
    # the same corners taken as pinhole pixels reproject badly or move the camera by centimetres
    try:
        wrong = calibrate(image, PINHOLE, cfg.markers, cfg.board, verify_layout=False)
    except Exception as exc:  # refused is also right: it must not pass as a good calibration
        assert "reproject" in str(exc) or "pose" in str(exc)
    else:
        assert np.abs(wrong.T_board_camera[:3, 3] - true_T_board_camera[:3, 3]).max() > 0.01


def test_the_frame_check_uses_the_lens_to_find_the_roi_pixels():
    cfg = StationConfig()
    T_world_camera = nominal_T_world_camera(cfg.camera)
    T_board_camera = invert(T_world_board_from_config(cfg.board)) @ T_world_camera
    cal = Calibration(T_board_camera, T_world_camera, 0.1, (0, 1))
    blank = np.zeros((576, 640), np.float32)
    frames = {
        k: Frame(blank, np.zeros((576, 640, 3), np.float32), blank.astype(np.uint8), k, 0.0)
        for k in (KINECT, PINHOLE)
    }
    seen = {k: CameraPerception(cfg).roi_pixels(f, cal) for k, f in frames.items()}
    # every pixel the lens puts on the ROI meets the board inside it, through the lens's rays
    rays = pixel_rays(KINECT).reshape(-1, 3)[seen[KINECT]].astype(float)
    d, t = rays @ T_board_camera[:3, :3].T, T_board_camera[:3, 3]
    s = -t[2] / d[:, 2]
    xy = t[:2] + s[:, None] * d[:, :2]
    x0, x1, y0, y1 = cfg.perception.roi_m[:4]
    assert (xy[:, 0] >= x0).all() and (xy[:, 0] <= x1).all()
    assert (xy[:, 1] >= y0).all() and (xy[:, 1] <= y1).all()
    assert set(seen[KINECT].tolist()) != set(seen[PINHOLE].tolist())
