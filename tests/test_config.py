"""The station file: defaults, overrides, and one clear error per kind of mistake."""

from __future__ import annotations

import pytest

from pinsa.config import StationConfig, load_station
from pinsa.errors import ConfigError


def write(tmp_path, text):
    p = tmp_path / "station.toml"
    p.write_text(text)
    return p


def test_defaults_are_the_papers_station():
    cfg = load_station(None)
    assert cfg.task.height_threshold_m == 0.025
    assert (cfg.camera.width, cfg.camera.height) == (640, 576)


def test_a_partial_file_overrides_only_what_it_names(tmp_path):
    cfg = load_station(write(tmp_path, "[task]\nmax_presses = 7\n[camera]\nfx = 500.0\n"))
    assert cfg.task.max_presses == 7 and cfg.camera.fx == 500.0
    assert cfg.camera.fy == StationConfig().camera.fy


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[tsak]\n", r"unknown section \[tsak\].*known sections"),
        ("[task]\nmax_press = 3\n", r"\[task\]: unknown key 'max_press'"),
        ("[task]\nheight_threshold_m = -0.01\n", r"\[task\].*height_threshold_m"),
        ("[task]\nmax_presses = 'many'\n", r"task\]\.max_presses: expected an integer"),
        ("[camera]\nfx = true\n", r"camera\]\.fx: expected a number"),
        ("[camera]\nposition_world_m = [1.0, 0.0]\n", r"expected 3 values, got 2"),
        ("[camera]\nposition_world_m = [1.0, 0.0, -0.2]\n", r"camera must be above the board"),
        ("[perception]\nroi_m = [0.2, -0.2, -0.2, 0.2, 0, 0.1]\n", r"min < max"),
        ("[board]\nworkspace_m = [-0.5, 0.5, -0.2, 0.2]\n", r"beyond the board"),
        ("[markers.board]\nid = 1\n", r"different ids"),
        ("[task\n", r"not valid TOML"),
    ],
)
def test_each_mistake_gives_one_line_naming_file_and_field(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_station(write(tmp_path, text))
    assert "\n" not in str(info.value)
    assert "station.toml" in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_station(tmp_path / "nope.toml")


def test_the_written_station_file_loads_back_equal(tmp_path):
    from pinsa.config import to_toml

    p = tmp_path / "station.toml"
    p.write_text(to_toml(StationConfig()))
    assert load_station(p) == StationConfig()
