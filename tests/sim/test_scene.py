import dataclasses

import cv2
import mujoco
import numpy as np
import pytest

from pinsa.config import MarkerConfig, StationConfig
from pinsa.dough import hand_profile
from pinsa.errors import ConfigError, InputError
from pinsa.geometry import apply, invert
from pinsa.perception.markers import detect_markers
from pinsa.sim.scene import (
    ARM_GROUP,
    HFIELD_MIN_SHOWN_M,
    LINK_OFFSETS_M,
    SimScene,
    scene_xml,
)
from pinsa.sim.station import SimStation, build_sim_station
from pinsa.station.layout import intrinsics_of, marker_corners_m
from pinsa.types import PressPoint


def project(T_world_camera, K, pts_world):
    p = apply(invert(T_world_camera), pts_world)
    uv = p[:, :2] / p[:, 2:3]
    return uv * [K.fx, K.fy] + [K.cx, K.cy]


def board_outline_world(st: SimStation):
    sx, sy = st.scene.cfg.board.size_m
    c = np.array(
        [[-sx / 2, -sy / 2, 0], [sx / 2, -sy / 2, 0], [sx / 2, sy / 2, 0], [-sx / 2, sy / 2, 0]]
    )
    return apply(st.truth_T_world_board, c)


def polygon_mask(uv, shape):
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, np.round(uv).astype(np.int32), 1)
    return mask.astype(bool)


def segmentation(st: SimStation):
    r = mujoco.Renderer(st.scene.model, st.scene.cfg.camera.height, st.scene.cfg.camera.width)
    try:
        r.enable_segmentation_rendering()
        r.update_scene(st.scene.data, camera=st.scene.camera_id)
        seg = r.render()
    finally:
        r.close()
    ids, types = seg[..., 0], seg[..., 1]
    geom = types == int(mujoco.mjtObj.mjOBJ_GEOM)
    arm_geoms = np.flatnonzero(st.scene.model.geom_group == ARM_GROUP)
    arm = geom & np.isin(ids, arm_geoms)
    dough = geom & (ids == st.scene.dough_geom_id)
    return arm, dough


def test_hfield_maps_dough_heights_exactly(station):
    scene, dough = station.scene, station.truth
    np.testing.assert_array_equal(scene.x_m, dough.x_m)
    np.testing.assert_array_equal(scene.y_m, dough.y_m)
    shown = np.where(dough.h_m >= HFIELD_MIN_SHOWN_M, dough.h_m, 0.0)
    np.testing.assert_allclose(scene.rendered_heights_m(), shown, atol=1e-7)
    # Cast rays down at cell centres: what MuJoCo draws there is the dough height (row = y).
    rng = np.random.default_rng(3)
    rows, cols = np.nonzero(dough.h_m > 0.005)
    pick = rng.integers(0, len(rows), 40)
    geomgroup = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # world only, not the arm
    gid = np.zeros(1, dtype=np.int32)
    for i, j in zip(rows[pick], cols[pick], strict=True):
        top = apply(station.truth_T_world_board, [dough.x_m[j], dough.y_m[i], 0.5])
        dist = mujoco.mj_ray(
            scene.model, scene.data, top, np.array([0.0, 0.0, -1.0]), geomgroup, 1, -1, gid
        )
        assert gid[0] == scene.dough_geom_id
        assert 0.5 - dist == pytest.approx(dough.h_m[i, j], abs=1e-6)


def test_bare_cells_show_the_board(station):
    scene = station.scene
    flat = np.zeros((len(scene.y_m), len(scene.x_m)))
    scene.write_heights(flat)
    gid = np.zeros(1, dtype=np.int32)
    top = apply(station.truth_T_world_board, [0.0, 0.0, 0.5])
    dist = mujoco.mj_ray(scene.model, scene.data, top, np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
    assert mujoco.mj_id2name(scene.model, mujoco.mjtObj.mjOBJ_GEOM, gid[0]) == "board"
    assert dist == pytest.approx(0.5, abs=1e-9)


def test_write_heights_rejects_bad_arrays(station):
    scene = station.scene
    good = np.zeros((len(scene.y_m), len(scene.x_m)))
    version = scene.hfield_version
    with pytest.raises(InputError, match="shape"):
        scene.write_heights(good.T[:-1])
    bad = good.copy()
    bad[3, 3] = -0.001
    with pytest.raises(InputError):
        scene.write_heights(bad)
    bad[3, 3] = np.nan
    with pytest.raises(InputError):
        scene.write_heights(bad)
    assert scene.hfield_version == version
    scene.write_heights(good)
    assert scene.hfield_version == version + 1


def test_arm_links_have_the_a0509_offsets(station):
    scene = station.scene
    scene.set_joints(np.zeros(6))  # zero pose: straight up
    p, R = scene.tcp_world()
    flange_z = sum(LINK_OFFSETS_M)
    body = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, "hand")
    np.testing.assert_allclose(scene.data.xpos[body], [0.0, 0.0, flange_z], atol=1e-12)
    # the hand hangs along the tool axis: the TCP is beyond the flange along +z
    assert p[2] > flange_z
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-12)


def test_marker_overlapping_the_dough_field_is_refused(station):
    cfg = StationConfig()
    markers = dataclasses.replace(
        cfg.markers, board=MarkerConfig(id=0, size_m=0.08, center_m=(0.15, 0.0, 0.0))
    )
    bad = cfg.replace(markers=markers)
    with pytest.raises(ConfigError, match="overlaps the dough"):
        scene_xml(bad, hand_profile(cfg.hand), station.truth.x_m, station.truth.y_m)


def test_markers_render_where_their_corners_project(station, need_gl):
    cfg = station.scene.cfg
    K = intrinsics_of(cfg.camera)
    with station.camera as cam:
        _, rgb = cam.render_exact()
    found = detect_markers(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), cfg.markers.dictionary)
    assert set(found) == {cfg.markers.board.id, cfg.markers.base.id}
    board_world = apply(station.truth_T_world_board, marker_corners_m(cfg.markers.board))
    base_world = marker_corners_m(cfg.markers.base)
    for mid, world in ((cfg.markers.board.id, board_world), (cfg.markers.base.id, base_world)):
        expected = project(station.truth_T_world_camera, K, world)
        # corner order too: a flipped or turned texture would fail here
        assert np.abs(found[mid] - expected).max() < 0.3


def test_camera_intrinsics_carry_over_off_centre(need_gl):
    base = StationConfig()
    cam = dataclasses.replace(base.camera, fx=490.0, fy=510.0, cx=339.5, cy=270.0)
    cfg = base.replace(camera=cam)
    st = build_sim_station(cfg, np.random.default_rng(1))
    K = intrinsics_of(cam)
    with st.camera as c:
        _, rgb = c.render_exact()
    found = detect_markers(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), cfg.markers.dictionary)
    world = marker_corners_m(cfg.markers.base)
    expected = project(st.truth_T_world_camera, K, world)
    assert np.abs(found[cfg.markers.base.id] - expected).max() < 0.3


def test_home_leaves_board_dough_and_markers_unoccluded(station, need_gl):
    cfg = station.scene.cfg
    K = intrinsics_of(cfg.camera)
    shape = (cfg.camera.height, cfg.camera.width)
    assert station.robot.at_home
    arm, dough = segmentation(station)
    board = polygon_mask(
        project(station.truth_T_world_camera, K, board_outline_world(station)), shape
    )
    base_marker = polygon_mask(
        project(station.truth_T_world_camera, K, marker_corners_m(cfg.markers.base)), shape
    )
    assert board.sum() > 20000 and base_marker.sum() > 100
    assert not (arm & board).any()
    assert not (arm & base_marker).any()
    assert dough.sum() > 1000  # the dough is in view


@pytest.mark.parametrize(
    "offset, yaw", [((0.0, 0.0), 0.3), ((0.03, -0.02), -1.2), ((-0.03, 0.03), 1.4)]
)
def test_press_pose_occludes_the_dough(station, need_gl, offset, yaw):
    robot = station.robot
    robot.connect()
    robot.set_board_frame(station.truth_T_world_board)
    hx, hy = station.truth.highest_xy_m()
    robot.press(PressPoint((hx + offset[0], hy + offset[1]), yaw))
    bottom = robot.last_plan[1].q_rad[-1]
    robot.pose_at(robot.q_home)
    _, dough_after = segmentation(station)  # the pressed dough, seen from Home
    robot.pose_at(bottom)
    arm, dough_press = segmentation(station)
    assert (arm & dough_after).sum() > 0.05 * dough_after.sum()
    assert dough_press.sum() < 0.95 * dough_after.sum()


def test_scene_is_rebuilt_identically(station):
    again = SimScene(station.scene.cfg, station.scene.hand, station.truth)
    assert again.xml == station.scene.xml
