"""The synthetic marker image and the random camera poses the marker tests render from."""

from __future__ import annotations

import numpy as np
import pytest

from pinsa.config import StationConfig
from pinsa.errors import InputError
from pinsa.geometry import apply, invert, look_at
from pinsa.station.layout import T_world_board_from_config, marker_corners_m
from pinsa.testing.marker_scene import random_camera_pose, render_marker_scene
from pinsa.types import Intrinsics

CFG = StationConfig()
CAM = CFG.camera
K = Intrinsics(CAM.width, CAM.height, CAM.fx, CAM.fy, CAM.cx, CAM.cy)


def project(T_world_camera: np.ndarray, pts_world: np.ndarray) -> np.ndarray:
    p = apply(invert(T_world_camera), pts_world) @ K.K.T
    return p[:, :2] / p[:, 2:3]


def test_render_is_deterministic_and_needs_an_rng_for_noise():
    T = random_camera_pose(np.random.default_rng(4), K, CFG.markers, CFG.board)
    a, b = (
        render_marker_scene(
            T, K, CFG.markers, CFG.board, rng=np.random.default_rng(5), noise_std=2.0
        )
        for _ in range(2)
    )
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        T, random_camera_pose(np.random.default_rng(4), K, CFG.markers, CFG.board)
    )
    with pytest.raises(InputError, match="rng"):
        render_marker_scene(T, K, CFG.markers, CFG.board, noise_std=1.0)


def test_random_camera_pose_sees_both_markers_from_the_asked_distance():
    rng = np.random.default_rng(0)
    T_wb = T_world_board_from_config(CFG.board)
    for _ in range(10):
        T = random_camera_pose(rng, K, CFG.markers, CFG.board, distance_m=(0.8, 1.2))
        for pts in (
            apply(T_wb, marker_corners_m(CFG.markers.board)),
            marker_corners_m(CFG.markers.base),
        ):
            uv = project(T, pts)
            assert (uv > 0).all() and (uv[:, 0] < K.width).all() and (uv[:, 1] < K.height).all()
        assert 0.7 < np.linalg.norm(T[:3, 3] - [0.4, -0.16, 0.0]) < 1.3
    with pytest.raises(InputError, match="no pose"):
        random_camera_pose(rng, K, CFG.markers, CFG.board, distance_m=(0.1, 0.11), max_tries=20)


def test_render_rejects_a_camera_below_the_table():
    T = look_at((0.45, 0.0, -0.5), (0.45, 0.0, -1.0), up=(1.0, 0.0, 0.0))
    with pytest.raises(InputError, match="behind the camera"):
        render_marker_scene(T, K, CFG.markers, CFG.board)
