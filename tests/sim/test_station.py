import math

import numpy as np
import pytest

from pinsa.config import StationConfig
from pinsa.dough.heightfield import Dough
from pinsa.geometry import invert, look_at
from pinsa.sim.camera import SimCamera
from pinsa.sim.robot import SimRobot
from pinsa.sim.station import build_sim_station, safety_envelope
from pinsa.station.base import SimClock, Station
from pinsa.station.layout import T_world_board_from_config


def test_build_wires_the_station_parts():
    cfg = StationConfig()
    st = build_sim_station(cfg, np.random.default_rng(0))
    assert isinstance(st, Station)
    assert isinstance(st.camera, SimCamera) and isinstance(st.robot, SimRobot)
    assert isinstance(st.clock, SimClock) and isinstance(st.truth, Dough)
    # one clock and one scene for all parts, the dough the robot presses is the truth
    assert st.camera.clock is st.clock and st.robot.clock is st.clock
    assert st.camera.scene is st.scene and st.robot.scene is st.scene
    assert st.robot.dough is st.truth
    assert st.robot.envelope == safety_envelope(cfg)
    assert st.robot.at_home and st.clock.now_s() == 0.0
    assert st.timing == "paper" and st.clock.processing_s == cfg.robot.paper_scan_latency_s
    np.testing.assert_allclose(
        st.scene.rendered_heights_m()[st.truth.h_m >= 2e-4],
        st.truth.h_m[st.truth.h_m >= 2e-4],
        atol=1e-8,  # the hfield holds float32
    )


def test_true_transforms_follow_the_station_file():
    cfg = StationConfig()
    st = build_sim_station(cfg, np.random.default_rng(0))
    T_wb = T_world_board_from_config(cfg.board)
    T_wc = look_at(cfg.camera.position_world_m, cfg.camera.target_world_m)
    np.testing.assert_allclose(st.truth_T_world_board, T_wb)
    np.testing.assert_allclose(st.truth_T_world_camera, T_wc)
    np.testing.assert_allclose(st.truth_T_board_camera, invert(T_wb) @ T_wc)
    # the MuJoCo camera sits at that pose, looking along its -z with +y up
    d = st.scene.data
    cam = st.scene.camera_id
    np.testing.assert_allclose(d.cam_xpos[cam], T_wc[:3, 3], atol=1e-12)
    R = d.cam_xmat[cam].reshape(3, 3)
    np.testing.assert_allclose(R[:, 0], T_wc[:3, 0], atol=1e-9)
    np.testing.assert_allclose(-R[:, 2], T_wc[:3, 2], atol=1e-9)
    # fovy follows fy at the image height (MuJoCo keeps the intrinsics in float32)
    fovy = 2 * math.degrees(math.atan(cfg.camera.height / 2 / cfg.camera.fy))
    assert st.scene.model.cam_fovy[cam] == pytest.approx(fovy, abs=1e-4)


def test_truth_is_not_mutated_by_copies_of_the_config():
    a = build_sim_station(StationConfig(), np.random.default_rng(3))
    b = build_sim_station(StationConfig(), np.random.default_rng(3))
    c = build_sim_station(StationConfig(), np.random.default_rng(4))
    np.testing.assert_array_equal(a.truth.h_m, b.truth.h_m)
    assert not np.array_equal(a.truth.h_m, c.truth.h_m)


def test_station_context_manager_connects_and_closes(need_gl):
    st = build_sim_station(StationConfig(), np.random.default_rng(0), timing="measured")
    with st:
        assert st.camera.connected and st.robot.connected
        assert st.clock.processing_s is None
    assert not st.camera.connected and not st.robot.connected
