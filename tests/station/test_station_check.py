"""``pinsa station --check`` says what connecting the robot changes on it, before it does (22, 10).

A check moves nothing, but connecting a Doosan switches its modes and re-creates its TCP and
tool on the controller: the operator is told first (the Doosan's own words: test_doosan).
"""

from __future__ import annotations

from fakes import FakeCamera, FakeRobot
from pinsa.config import RobotConfig, StationConfig
from pinsa.hardware import CheckJob, check_station
from pinsa.station.base import SimClock


class _Robot(FakeRobot):
    def __init__(self, timeline: list[str]) -> None:
        super().__init__(SimClock())
        self.timeline = timeline

    def describe(self) -> dict[str, str]:
        return {"robot": "a fake", "on_connect": "re-creates its TCP and tool; it moves nothing"}

    def _connect(self) -> None:
        self.timeline.append("connect")


def _check(monkeypatch, timeline: list[str], **job) -> str:
    monkeypatch.setattr("pinsa.hardware.open_camera", lambda config, rng: FakeCamera(SimClock()))
    monkeypatch.setattr("pinsa.hardware.open_robot", lambda config: _Robot(timeline))
    config = StationConfig(robot=RobotConfig(backend="doosan"))
    return check_station(CheckJob(config=config, **job)).summary()


def test_the_check_says_what_connecting_changes_before_it_connects(monkeypatch):
    timeline: list[str] = []
    summary = _check(monkeypatch, timeline, say=timeline.append)
    assert timeline == [
        "pinsa station --check: connecting the robot (doosan) re-creates its TCP and tool; it "
        "moves nothing",
        "connect",
    ]
    assert "on_connect   re-creates its TCP and tool" in summary


def test_by_default_it_is_said_on_stderr(monkeypatch, capsys):
    _check(monkeypatch, [])
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("pinsa station --check: connecting the robot (doosan) ")
