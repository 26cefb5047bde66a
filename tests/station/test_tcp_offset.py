"""A Doosan TCP offset behind the flange, or shorter than the hand, is refused (issue 22, 10).

A TCP the controller thinks shorter than the hand puts the real fingertip lower than pinsa asks:
into the board. The station file is refused when it is loaded, so every verb (``run``,
``station --check``) stops before anything connects.
"""

from __future__ import annotations

import pytest

from pinsa.cli import main
from pinsa.config import load_station
from pinsa.errors import ConfigError


def _station(tmp_path, tcp: str, backend: str = "doosan"):
    path = tmp_path / "station.toml"
    path.write_text(f'[robot]\nbackend = "{backend}"\n[robot.doosan]\ntcp_offset_m = {tcp}\n')
    return path


@pytest.mark.parametrize(
    ("tcp", "says"),
    [
        ("[0.0, 0.0, -0.19]", "has z = -0.19 m: the fingertip behind the flange"),
        ("[0.19, 0.0, 0.0]", "has z = 0 m: the fingertip behind the flange"),
        ("[0.0, 0.0, 0.05]", "has z = 0.05 m, shorter than the hand: [hand] stands 0.085 m"),
    ],
    ids=["behind", "beside", "short"],
)
def test_a_tcp_behind_the_flange_or_shorter_than_the_hand_is_refused(tmp_path, tcp, says):
    path = _station(tmp_path, tcp)
    with pytest.raises(ConfigError) as info:
        load_station(path)
    text = str(info.value)
    assert text.startswith(f"{path}: [robot.doosan] tcp_offset_m ") and says in text
    assert "\n" not in text


def test_a_measured_tcp_loads_and_an_unused_doosan_section_is_not_checked(tmp_path):
    assert load_station(_station(tmp_path, "[0.0, 0.0, 0.19]")).robot.doosan.tcp_offset_m[2] == (
        0.19
    )
    assert load_station(_station(tmp_path, "[0.0, 0.0, 0.05]", backend="none"))


def test_station_check_refuses_it_before_connecting_anything(tmp_path, capsys):
    path = _station(tmp_path, "[0.0, 0.0, -0.19]")
    assert main(["station", "--station", str(path), "--check"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pinsa: error: {path}: [robot.doosan] tcp_offset_m has z = -0.19 m")
    assert err.count("\n") == 1
