import dataclasses
import math

import numpy as np
import pytest

from pinsa.config import RobotConfig, StationConfig, from_table
from pinsa.errors import ConfigError
from pinsa.geometry import apply, make_transform, rot_z
from pinsa.names import TIMING_PROFILES
from pinsa.sim.kinematics import hand_rotation
from pinsa.sim.robot import table1_fit, timing_profile
from pinsa.sim.station import build_sim_station
from pinsa.types import PressPoint


def connected(station, T_world_board=None):
    station.robot.connect()
    station.robot.set_board_frame(
        station.truth_T_world_board if T_world_board is None else T_world_board
    )
    return station.robot


class NoDough:
    """Stands in for the dough when only the arm's motion is under test."""

    def __init__(self, h_m):
        self.h_m = h_m

    def press(self, xy_m, yaw_rad):
        pass


# ---- inverse kinematics ----------------------------------------------------------------------


def test_ik_reaches_workspace_targets_within_limits(station):
    robot = station.robot
    kin = robot.kin
    rng = np.random.default_rng(0)
    q = robot.q_home
    for _ in range(60):
        x, y = rng.uniform(-0.12, 0.12, 2)
        z = rng.uniform(0.0, 0.1)
        yaw = rng.uniform(-math.pi / 2, math.pi / 2)
        p = apply(station.truth_T_world_board, [x, y, z])
        res = kin.solve(p, hand_rotation(yaw), q)
        assert res.ok, (x, y, z, yaw)
        assert kin.within_limits(res.q_rad)
        p_fk, R_fk = kin.fk(res.q_rad)
        np.testing.assert_allclose(p_fk, p, atol=2e-5)
        np.testing.assert_allclose(R_fk, hand_rotation(yaw), atol=2e-4)
        q = res.q_rad


def test_ik_reports_unreachable_targets(station):
    kin = station.robot.kin
    res = kin.solve(np.array([1.5, 0.0, 0.2]), hand_rotation(0.0), station.robot.q_home)
    assert not res.ok and res.position_error_m > 0.3


def test_jacobian_matches_finite_differences(station):
    kin = station.robot.kin
    q = station.robot.q_home + 0.1
    J = kin.jacobian(q)
    eps = 1e-6
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = eps
        p1, _ = kin.fk(q + dq)
        p0, _ = kin.fk(q - dq)
        np.testing.assert_allclose(J[:3, k], (p1 - p0) / (2 * eps), atol=1e-6)


# ---- press primitive -------------------------------------------------------------------------


def test_press_lands_on_the_point_and_presses_the_dough(station):
    robot = connected(station)
    dough = station.truth
    xy = dough.highest_xy_m()
    h0 = float(dough.sample_height_m(*xy))
    v0 = dough.volume_m3()
    version = station.scene.hfield_version
    result = robot.press(PressPoint(xy, 0.4))
    assert result.ok
    _, press, clear = robot.last_plan
    bottom_board = apply(np.linalg.inv(station.truth_T_world_board), press.tcp_world_m[-1])
    np.testing.assert_allclose(bottom_board, [xy[0], xy[1], 0.0], atol=2e-5)
    assert robot.last_contact_xy_m == pytest.approx(xy, abs=2e-5)
    assert robot.last_contact_yaw_rad == pytest.approx(0.4, abs=1e-3)
    # the descent is a vertical line from the approach height
    top = apply(np.linalg.inv(station.truth_T_world_board), press.tcp_world_m)
    np.testing.assert_allclose(top[:, :2], np.tile(xy, (len(top), 1)), atol=2e-5)
    assert top[0, 2] == pytest.approx(robot.config.approach_height_m, abs=2e-5)
    assert np.all(np.diff(top[:, 2]) <= 1e-9)
    # the dough was pressed and the hfield rewritten
    assert float(dough.sample_height_m(*xy)) < h0 - 0.005
    assert dough.volume_m3() == pytest.approx(v0, rel=1e-9)
    assert station.scene.hfield_version > version
    np.testing.assert_allclose(
        station.scene.rendered_heights_m(), np.where(dough.h_m >= 2e-4, dough.h_m, 0), atol=1e-7
    )
    # the arm ends at the clear pose above the point, not at Home
    assert not robot.at_home
    np.testing.assert_allclose(robot.joints_rad, clear.q_rad[-1])
    assert station.clock.now_s() == pytest.approx(result.duration_s)


def test_calibration_error_moves_the_press_on_the_dough(station):
    # the robot believes the board is 5 mm further along world x than it is
    T_believed = make_transform(rot_z(0.0), [0.005, 0.0, 0.0]) @ station.truth_T_world_board
    robot = connected(station, T_believed)
    xy = (0.02, -0.01)
    robot.press(PressPoint(xy, 0.0))
    assert robot.last_contact_xy_m == pytest.approx((xy[0] + 0.005, xy[1]), abs=2e-5)


def test_home_returns_and_takes_time(station):
    robot = connected(station)
    robot.press(PressPoint((0.0, 0.0), 0.0))
    t = station.clock.now_s()
    res = robot.home()
    assert res.ok and res.duration_s > 0.5
    assert robot.at_home
    assert station.clock.now_s() == pytest.approx(t + res.duration_s)
    again = robot.home()  # already there: no motion, no time
    assert again.duration_s == 0.0


@pytest.mark.parametrize("profile", TIMING_PROFILES)
def test_trajectories_respect_joint_and_tcp_speed_limits(profile):
    st = build_sim_station(StationConfig(), np.random.default_rng(2), timing=profile)
    robot = connected(st)
    robot.dough = NoDough(st.truth.h_m)
    prof = robot.profile
    rng = np.random.default_rng(3)
    for _ in range(4):
        xy = tuple(rng.uniform(-0.1, 0.1, 2))
        robot.press(PressPoint(xy, float(rng.uniform(-1.5, 1.5))))
        segments = [*robot.last_plan]
        robot.home()
        segments += robot.last_plan
        for seg in segments:
            if seg.duration_s == 0:
                continue
            dt = np.diff(seg.times_s)
            qd = np.abs(np.diff(seg.q_rad, axis=0)) / dt[:, None]
            # mean speeds between samples stay under the peak limit
            assert np.all(qd <= np.asarray(prof.joint_speed_rad_s) * 1.001), seg.name
            v = np.linalg.norm(np.diff(seg.tcp_world_m, axis=0), axis=1) / dt
            assert v.max() <= prof.tcp_speed_limit_m_s * 1.001, seg.name


def test_paper_profile_matches_the_table1_fit():
    a, b = table1_fit()
    assert a == pytest.approx(3.51, abs=0.01) and b == pytest.approx(4.39, abs=0.01)
    st = build_sim_station(StationConfig(), np.random.default_rng(4), timing="paper")
    robot = connected(st)
    robot.dough = NoDough(st.truth.h_m)
    rng = np.random.default_rng(5)
    press_s, scan_s = [], []
    frame_s = 1.0 / st.scene.cfg.camera.fps
    for _ in range(12):
        xy = tuple(rng.uniform(-0.1, 0.1, 2))
        press_s.append(robot.press(PressPoint(xy, float(rng.uniform(-1.5, 1.5)))).duration_s)
        home_s = robot.home().duration_s
        scan_s.append(home_s + frame_s + st.clock.charge_processing(0.0))
    assert float(np.median(press_s)) == pytest.approx(a, rel=0.1)
    assert float(np.median(scan_s)) == pytest.approx(b, rel=0.1)


def test_measured_profile_is_faster_and_charges_processing_as_measured():
    times = {}
    for name in TIMING_PROFILES:
        st = build_sim_station(StationConfig(), np.random.default_rng(6), timing=name)
        robot = connected(st)
        robot.dough = NoDough(st.truth.h_m)
        times[name] = robot.press(PressPoint((0.03, 0.02), 0.2)).duration_s
        if name == "measured":
            assert st.clock.processing_s is None
            assert st.clock.charge_processing(0.123) == pytest.approx(0.123)
    assert times["measured"] < 0.7 * times["paper"]


def test_unknown_timing_profile_lists_the_known_ones():
    with pytest.raises(ConfigError, match="paper, measured"):
        build_sim_station(StationConfig(), np.random.default_rng(0), timing="fast")
    with pytest.raises(ConfigError, match="known profiles"):
        timing_profile(RobotConfig(), "")


def test_robot_config_is_validated_on_load():
    with pytest.raises(ConfigError, match="A0509"):
        from_table(RobotConfig, {"joint_speed_deg_s": [400, 180, 180, 360, 360, 360]}, "[robot]")
    with pytest.raises(ConfigError, match="cartesian_speed_m_s"):
        from_table(RobotConfig, {"cartesian_speed_m_s": 1.5}, "[robot]")
    with pytest.raises(ConfigError, match="home_joints_deg"):
        from_table(RobotConfig, {"home_joints_deg": [0, 0, 170, 0, 0, 0]}, "[robot]")
    cfg = from_table(RobotConfig, {"paper_scan_latency_s": 3.0}, "[robot]")
    assert cfg.paper_scan_latency_s == 3.0


def test_approach_height_must_match_the_envelope():
    cfg = StationConfig()
    st = build_sim_station(cfg, np.random.default_rng(0))
    env = dataclasses.replace(st.robot.envelope, approach_height_m=0.2)
    from pinsa.sim.robot import SimRobot

    with pytest.raises(ConfigError, match="approach_height_m"):
        SimRobot(st.scene, cfg.robot, st.robot.profile, env, st.clock, st.truth)


def test_same_seed_same_episode_of_presses():
    heights = []
    for _ in range(2):
        st = build_sim_station(StationConfig(), np.random.default_rng(9))
        robot = connected(st)
        for _ in range(3):
            robot.press(PressPoint(st.truth.highest_xy_m(), 0.3))
        robot.home()
        heights.append((st.truth.h_m.copy(), st.clock.now_s()))
    np.testing.assert_array_equal(heights[0][0], heights[1][0])
    assert heights[0][1] == heights[1][1]
