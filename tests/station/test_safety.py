import dataclasses
import math

import numpy as np
import pytest

from pinsa.config import RobotConfig, StationConfig
from pinsa.errors import SafetyError
from pinsa.geometry import make_transform, rot_z
from pinsa.sim.robot import SimRobot
from pinsa.sim.station import SimStation, build_sim_station
from pinsa.station.safety import SafetyEnvelope
from pinsa.types import PressPoint


def make_station(cfg: StationConfig | None = None) -> SimStation:
    st = build_sim_station(cfg or StationConfig(), np.random.default_rng(0))
    st.robot.connect()
    st.robot.set_board_frame(st.truth_T_world_board)
    return st


class Snapshot:
    """Everything a refused motion must leave untouched."""

    def __init__(self, st: SimStation):
        self.q = st.robot.joints_rad.copy()
        self.h = st.truth.h_m.copy()
        self.t = st.clock.now_s()
        self.version = st.scene.hfield_version
        self.presses = st.robot.presses_done

    def assert_unchanged(self, st: SimStation) -> None:
        np.testing.assert_array_equal(st.robot.joints_rad, self.q)
        np.testing.assert_array_equal(st.truth.h_m, self.h)
        assert st.clock.now_s() == self.t
        assert st.scene.hfield_version == self.version
        assert st.robot.presses_done == self.presses


def refused(st: SimStation, point: PressPoint, match: str) -> None:
    snap = Snapshot(st)
    with pytest.raises(SafetyError, match=match):
        st.robot.press(point)
    snap.assert_unchanged(st)


@pytest.fixture
def st() -> SimStation:
    station = make_station()
    # start from a pressed pose, not Home, so "unchanged" is not trivially Home
    station.robot.press(PressPoint((0.0, 0.0), 0.0))
    return station


@pytest.mark.parametrize("xy", [(0.25, 0.0), (0.0, -0.21), (-0.3, 0.3)])
def test_targets_off_the_board_workspace(st, xy):
    refused(st, PressPoint(xy, 0.0), "outside the board workspace")


@pytest.mark.parametrize(
    "point",
    [
        PressPoint((math.nan, 0.0), 0.0),
        PressPoint((0.0, math.inf), 0.0),
        PressPoint((0.0, 0.0), math.nan),
        PressPoint((0.0, 0.0), -math.inf),
    ],
)
def test_non_finite_targets(st, point):
    refused(st, point, "not finite")


def test_targets_below_the_board():
    cfg = StationConfig()
    st = make_station(cfg)
    below = dataclasses.replace(cfg.robot, approach_height_m=-0.05)  # a bad primitive
    env = SafetyEnvelope(cfg.board.workspace_m, approach_height_m=-0.05)
    robot = SimRobot(st.scene, below, st.robot.profile, env, st.clock, st.truth)
    robot.connect()
    robot.set_board_frame(st.truth_T_world_board)
    st.robot = robot
    refused(st, PressPoint((0.0, 0.0), 0.0), "below the board")
    # the envelope itself, with a contact tolerance of 2 mm
    env.check_world_target(np.array([0.45, 0.0, -0.0019]), st.truth_T_world_board)
    with pytest.raises(SafetyError, match="below the board"):
        env.check_world_target(np.array([0.45, 0.0, -0.0021]), st.truth_T_world_board)


def test_targets_out_of_reach(st):
    # the robot believes the board stands 0.4 m further out than it does
    far = make_transform(rot_z(0.0), [0.4, 0.0, 0.0]) @ st.truth_T_world_board
    st.robot.set_board_frame(far)
    refused(st, PressPoint((0.1, 0.0), 0.0), "exceeds reach")


def test_targets_too_close_to_the_base(st):
    near = make_transform(rot_z(0.0), [-0.4, 0.0, 0.0]) @ st.truth_T_world_board
    st.robot.set_board_frame(near)
    refused(st, PressPoint((0.0, 0.0), 0.0), "too close to the base")


def test_reachable_by_the_envelope_but_not_by_the_arm(st):
    # the near edge with the fingers pointing away from the base folds the elbow past J3's limit
    refused(st, PressPoint((-0.19, 0.0), 0.0), "no joint solution")


def test_joint_limits():
    base = StationConfig()
    limits = list(RobotConfig().joint_limits_deg)
    limits[0] = (-5.0, 5.0)  # J1 may hardly turn
    cfg = base.replace(robot=dataclasses.replace(base.robot, joint_limits_deg=tuple(limits)))
    st = make_station(cfg)
    np.testing.assert_allclose(np.degrees(st.scene.joint_limits_rad[0]), [-5.0, 5.0])
    refused(st, PressPoint((0.0, 0.15), 0.0), "joint")
    # a target straight ahead still works
    assert st.robot.press(PressPoint((0.0, 0.0), 0.0)).ok
    assert abs(st.robot.joints_rad[0]) <= math.radians(5.0) + 1e-9


def test_pose_outside_the_joint_limits_is_refused(st):
    snap = Snapshot(st)
    q = st.robot.q_home.copy()
    q[2] = math.radians(170.0)
    with pytest.raises(SafetyError):
        st.robot.pose_at(q)
    with pytest.raises(SafetyError):
        st.robot.pose_at(np.full(6, np.nan))
    snap.assert_unchanged(st)


def test_a_refused_target_does_not_block_the_next_press(st):
    refused(st, PressPoint((0.3, 0.0), 0.0), "outside")
    assert st.robot.press(PressPoint((0.05, 0.0), 0.0)).ok
    assert st.robot.home().ok and st.robot.at_home
