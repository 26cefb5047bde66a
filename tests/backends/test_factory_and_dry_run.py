"""Which stations the factory builds, the dry run (plans checked, nothing moved), --confirm."""

from __future__ import annotations

import numpy as np
import pytest

from fakes import ScriptedPerception, fake_station
from pinsa.backends.dryrun import DryRunRobot
from pinsa.backends.factory import known_stations, open_camera, open_robot, open_station
from pinsa.config import RobotConfig, StationConfig, TaskConfig
from pinsa.errors import ConfigError
from pinsa.loop import run_episode
from pinsa.run import simulate_episode
from pinsa.station.layout import CameraConfig
from pinsa.strategies import StrategyContext, make_strategy
from pinsa.strategies.base import Strategy
from pinsa.types import PressPoint

CTX = StrategyContext(workspace_m=(-0.19, 0.19, -0.19, 0.19))
DRY = StationConfig(robot=RobotConfig(backend="none"))


def test_the_live_camera_pairs_with_every_robot_a_replay_only_with_none_the_sim_with_its_own():
    pairs = set(known_stations())
    assert {("sim", "sim"), ("sim", "none")} <= pairs
    assert {("kinect", "doosan"), ("kinect", "none"), ("replay", "none")} <= pairs
    assert ("sim", "doosan") not in pairs and ("kinect", "sim") not in pairs
    assert ("replay", "doosan") not in pairs
    # the camera-free model station is a simulated pair of its own (pinsa.sim.model)
    assert ("model", "model") in pairs and ("model", "sim") not in pairs


@pytest.mark.parametrize(
    ("camera", "robot"), [("model", "sim"), ("sim", "model"), ("model", "none")]
)
def test_the_model_station_pairs_only_with_itself_refused_before_anything_opens(
    monkeypatch, camera, robot
):
    monkeypatch.setattr("pinsa.backends.factory._load", pytest.fail)
    cfg = StationConfig(camera=CameraConfig(backend=camera), robot=RobotConfig(backend=robot))
    with pytest.raises(ConfigError, match="simulated camera sees the simulated arm") as err:
        open_station(cfg, np.random.default_rng(0))
    assert "camera 'model' with robot 'model'" in str(err.value)


def test_a_replayed_camera_never_drives_a_moving_arm(monkeypatch):
    # refused before anything opens: neither the recording nor rosbridge is touched
    monkeypatch.setattr("pinsa.backends.factory._load", pytest.fail)
    cfg = StationConfig(
        camera=CameraConfig(backend="replay", replay_path="r.npz"),
        robot=RobotConfig(backend="doosan"),
    )
    for opening in (lambda: open_station(cfg, np.random.default_rng(0)), lambda: open_robot(cfg)):
        with pytest.raises(ConfigError) as err:
            opening()
        message = str(err.value)
        assert "never drives an arm that moves" in message and "\n" not in message
        assert 'dry run ([robot] backend = "none")' in message


@pytest.mark.parametrize(("camera", "robot"), [("sim", "doosan"), ("replay", "sim")])
def test_a_simulated_half_with_a_real_half_is_refused_with_the_pairs_there_are(camera, robot):
    cfg = StationConfig(
        camera=CameraConfig(backend=camera, replay_path="r.npz"), robot=RobotConfig(backend=robot)
    )
    with pytest.raises(ConfigError, match="simulated camera sees the simulated arm") as err:
        open_station(cfg, np.random.default_rng(0))
    assert "camera 'kinect' with robot 'doosan'" in str(err.value)


def test_open_robot_has_no_simulated_arm_alone_and_a_dry_run_robot_for_none():
    assert open_robot(StationConfig()) is None
    assert isinstance(open_robot(DRY), DryRunRobot)
    assert type(open_camera(StationConfig(), np.random.default_rng(0))).__name__ == "SimCamera"


@pytest.mark.slow
@pytest.mark.usefixtures("need_gl")
def test_a_dry_run_on_the_simulated_camera_plans_checks_and_moves_nothing():
    sim = simulate_episode(DRY, "twin-search", 0)
    ep = sim.episode
    assert ep.outcome == "dry_run" and ep.n_scans == 1
    assert ep.presses >= 1 and all(p.ok and p.duration_s == 0.0 for p in ep.scans[0].presses)
    # the dough was never touched: its volume and height are what it was drawn with
    assert sim.volume_end_m3 == sim.volume_start_m3
    wet = simulate_episode(StationConfig(task=TaskConfig(max_presses=1)), "twin-search", 0)
    assert sim.true_final_height_m > wet.true_final_height_m
    # the plan is the one the real run starts with
    assert ep.scans[0].presses[0].xy_m == wet.episode.scans[0].presses[0].xy_m


class _OffBoard(Strategy):
    name = "off-board"

    def plan(self, state, rng):
        return [PressPoint((0.0, 0.0), 0.0), PressPoint((0.5, 0.0), 0.0)]

    def safe_plan(self, state, rng):  # bypass the clipping: the robot's envelope must refuse it
        return self.plan(state, rng)


def test_a_dry_run_refuses_what_the_envelope_refuses_and_keeps_the_rest():
    station, _, robot = fake_station()
    dry = DryRunRobot(robot.envelope)
    station.robot = dry
    with station:
        ep = run_episode(
            station,
            _OffBoard(CTX),
            StationConfig(),
            np.random.default_rng(0),
            perception=ScriptedPerception(robot),
        )
    assert ep.outcome == "dry_run" and "1 of 2" in ep.reason
    assert [p.point.xy_m for p in dry.planned] == [(0.0, 0.0)]
    assert [e.kind for e in ep.events] == ["target_refused"]
    assert np.allclose(dry.planned[0].bottom_world_m, [0.45, 0.0, 0.0])


@pytest.mark.parametrize("answer", [False, True])
def test_confirm_is_asked_once_before_the_first_press_and_a_no_presses_nothing(answer):
    station, _, robot = fake_station()
    asked: list[int] = []

    def confirm(state, plan):
        asked.append(len(plan))
        return answer

    with station:
        ep = run_episode(
            station,
            make_strategy("greedy", CTX),
            StationConfig(),
            np.random.default_rng(0),
            perception=ScriptedPerception(robot, h0_m=0.04, drop_m=0.005),
            confirm=confirm,
        )
    assert asked == [1]
    if answer:
        assert ep.outcome == "flat" and len(robot.pressed) == 3
    else:
        assert ep.outcome == "aborted" and "declined" in ep.reason and robot.pressed == []


def test_ctrl_c_during_a_press_propagates_and_moves_nothing_more():
    station, _, robot = fake_station()
    homes: list[float] = []
    real_home = robot._home

    def home():
        homes.append(robot.clock.now_s())
        return real_home()

    def interrupted(*args):
        raise KeyboardInterrupt

    robot._home = home
    robot._press = interrupted
    with station, pytest.raises(KeyboardInterrupt):
        run_episode(
            station,
            make_strategy("greedy", CTX),
            StationConfig(),
            np.random.default_rng(0),
            perception=ScriptedPerception(robot),
        )
    assert len(homes) == 1  # the Home before the first scan, none after the interrupt


class _AllOffBoard(_OffBoard):
    def plan(self, state, rng):
        return [PressPoint((0.5, 0.0), 0.0)]


def test_a_dry_run_whose_every_target_is_refused_ends_aborted_as_a_real_run_would():
    station, _, robot = fake_station()
    station.robot = DryRunRobot(robot.envelope)
    with station:
        ep = run_episode(
            station,
            _AllOffBoard(CTX),
            StationConfig(),
            np.random.default_rng(0),
            perception=ScriptedPerception(robot),
        )
    assert ep.outcome == "aborted" and "refused by the safety envelope" in ep.reason
