"""The numpy A0509 model (``pinsa.station.arm``) is the simulated arm: same chain, same solids,
and the station file's view check sees what the simulated camera renders."""

from __future__ import annotations

import dataclasses

import cv2
import mujoco
import numpy as np
import pytest

import pinsa.config as config
from pinsa.config import StationConfig, check_station_file
from pinsa.dough import hand_profile
from pinsa.errors import ConfigError
from pinsa.geometry import apply, invert
from pinsa.sim.scene import ARM_GROUP
from pinsa.sim.station import build_sim_station
from pinsa.station.arm import (
    FLANGE,
    LINK_SOLIDS,
    MIN_REACH_M,
    REACH_M,
    hand_solids,
    link_frames,
    solids_world,
    tcp_pose,
)
from pinsa.station.layout import marker_corners_m
from pinsa.station.safety import SafetyEnvelope

BODIES = ("link1", "link2", "link3", "link4", "link5", "link6", "hand")
#: Home poses that hide part of the view in the simulated camera's image (checked below).
HIDES_ROI = (0.0, 20.0, 100.0, 0.0, 60.0, 0.0)
HIDES_BASE_MARKER = (-73.0, 20.0, 140.0, 74.0, 3.0, 29.0)


@pytest.fixture(scope="module")
def station():
    return build_sim_station(StationConfig(), np.random.default_rng(0))


def _random_poses(n: int, seed: int) -> np.ndarray:
    lim = np.radians(np.array(StationConfig().robot.joint_limits_deg, dtype=float))
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], (n, 6))


def test_the_chain_and_the_tcp_are_the_scenes(station):
    scene = station.scene
    hand = hand_profile(scene.cfg.hand)
    for q in _random_poses(20, 1):
        scene.set_joints(q)
        frames = link_frames(q)
        for k, name in enumerate(BODIES):
            body = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, name)
            np.testing.assert_allclose(frames[k][:3, 3], scene.data.xpos[body], atol=1e-12)
            np.testing.assert_allclose(
                frames[k][:3, :3], scene.data.xmat[body].reshape(3, 3), atol=1e-12
            )
        p, R = scene.tcp_world()
        T = tcp_pose(q, hand)
        # the MJCF writes the site with 9 significant digits
        np.testing.assert_allclose(T[:3, 3], p, atol=1e-8)
        np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
    assert BODIES.index("hand") == FLANGE


def test_every_arm_geom_of_the_scene_is_one_of_the_models_solids(station):
    m, scene = station.scene.model, station.scene
    q = _random_poses(1, 2)[0]
    scene.set_joints(q)
    a, b, r = solids_world(q, hand_profile(scene.cfg.hand))
    hand_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand")
    round_ = {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
    arm = [g for g in range(m.ngeom) if m.geom_group[g] == ARM_GROUP and m.geom_type[g] in round_]
    assert len(arm) == 17  # 7 link geoms, 9 hand capsules (5 fingers, 4 palm rims), the mount
    for g in arm:
        centre = scene.data.geom_xpos[g]
        axis = scene.data.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g][1]
        p0, p1 = centre - axis, centre + axis
        ends = np.minimum(
            np.maximum(np.abs(a - p0).max(1), np.abs(b - p1).max(1)),
            np.maximum(np.abs(a - p1).max(1), np.abs(b - p0).max(1)),
        )
        # the MJCF writes 9 significant digits
        assert np.any((np.abs(r - m.geom_size[g][0]) < 1e-9) & (ends < 1e-7)), (
            f"geom {g} (size {m.geom_size[g]}) has no solid in pinsa.station.arm"
        )
    links = [g for g in arm if m.geom_bodyid[g] != hand_body]
    assert len(links) == len(LINK_SOLIDS)
    # the hand's solids: its capsules and mount, plus lines that fill the palm's box
    assert len(hand_solids(hand_profile(scene.cfg.hand))) > len(arm) - len(links)


def test_the_safety_envelope_takes_its_reach_from_the_arm():
    env = SafetyEnvelope(workspace_m=(-0.1, 0.1, -0.1, 0.1))
    assert (env.reach_m, env.min_reach_m) == (REACH_M, MIN_REACH_M)


class _ArmView:
    """Which pixels of the simulated camera's image show the arm, at a given pose."""

    def __init__(self, station) -> None:
        self.station = station
        cam = station.scene.cfg.camera
        self.renderer = mujoco.Renderer(station.scene.model, cam.height, cam.width)
        self.renderer.enable_segmentation_rendering()
        self.arm_geoms = np.flatnonzero(station.scene.model.geom_group == ARM_GROUP)

    def __call__(self, q_deg) -> np.ndarray:
        scene = self.station.scene
        scene.set_joints(np.radians(q_deg))
        try:
            self.renderer.update_scene(scene.data, camera=scene.camera_id)
            seg = self.renderer.render()
        finally:
            scene.set_joints(self.station.robot.q_home)
        geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
        return geom & np.isin(seg[..., 0], self.arm_geoms)

    def close(self) -> None:
        self.renderer.close()


@pytest.fixture(scope="module")
def arm_view(station):
    view = _ArmView(station)
    yield view
    view.close()


def _image_mask(station, world) -> np.ndarray:
    cam = station.scene.cfg.camera
    p = apply(invert(station.truth_T_world_camera), world)
    uv = p[:, :2] / p[:, 2:3] * [cam.fx, cam.fy] + [cam.cx, cam.cy]
    mask = np.zeros((cam.height, cam.width), np.uint8)
    cv2.fillConvexPoly(mask, np.round(uv).astype(np.int32), 1)
    return mask.astype(bool)


def _view_masks(station) -> dict[str, np.ndarray]:
    cfg = station.scene.cfg
    x0, x1, y0, y1 = cfg.perception.roi_m[:4]
    roi = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
    return {
        "ROI": _image_mask(station, apply(station.truth_T_world_board, roi)),
        "board marker": _image_mask(
            station, apply(station.truth_T_world_board, marker_corners_m(cfg.markers.board))
        ),
        "base marker": _image_mask(station, marker_corners_m(cfg.markers.base)),
    }


def _check(q_deg) -> str:
    cfg = StationConfig()
    cfg = cfg.replace(robot=dataclasses.replace(cfg.robot, home_joints_deg=tuple(q_deg)))
    try:
        check_station_file(cfg, "station.toml")
    except ConfigError as exc:
        return str(exc)
    return ""


def test_the_view_check_refuses_what_the_simulated_camera_sees_hidden(need_gl, station, arm_view):
    masks = _view_masks(station)
    home = StationConfig().robot.home_joints_deg
    cases = [(home, ""), (HIDES_ROI, "ROI"), (HIDES_BASE_MARKER, "base marker")]
    for q, hidden in cases:
        arm = arm_view(q)
        seen = {k for k, m in masks.items() if np.count_nonzero(arm & m) > 20}
        assert seen == ({hidden} if hidden else set()), q
        msg = _check(q)
        assert (hidden in msg and "home_joints_deg" in msg) if hidden else msg == "", msg


def test_the_view_check_misses_no_pose_the_camera_sees_hidden(
    need_gl, station, arm_view, monkeypatch
):
    # without its safety margin the check is still conservative: never a hidden view let through
    monkeypatch.setattr(config, "ARM_VIEW_MARGIN_M", 0.0)
    masks = _view_masks(station)
    q_all = np.degrees(_random_poses(400, 3))
    tried = flagged = 0
    for q in q_all:
        msg = _check(tuple(float(v) for v in q))
        if msg and "in the camera's view" not in msg:
            continue  # refused for another reason (none expected here)
        arm = arm_view(q)
        hidden = any(np.count_nonzero(arm & m) > 0 for m in masks.values())
        tried += 1
        flagged += bool(msg)
        assert msg or not hidden, f"pose {q.round(1).tolist()} hides the view, not refused"
        if tried >= 40:
            break
    assert tried == 40 and 0 < flagged < tried
