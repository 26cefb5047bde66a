"""Station files that are only wrong as a whole (camera and board together), and the new [task]
and [faults] fields: one line naming the file and the field."""

from __future__ import annotations

import pytest

from pinsa.config import load_station
from pinsa.errors import ConfigError


@pytest.mark.parametrize(
    ("text", "match"),
    [
        # the board stands on a 0.8 m table; a camera at 0.7 m is under its surface
        ("[board]\norigin_world_m = [0.45, 0.0, 0.8]\n", r"camera\] position_world_m is -0.100 m"),
        ("[camera]\ntarget_world_m = [1.02, 0.0, 0.71]\n", r"at least 5 cm from position_world_m"),
        ("[camera]\ntarget_world_m = [1.02, 0.0, 0.0]\n", r"looks straight up or down"),
        ("[camera]\ntarget_world_m = [2.0, 0.0, 0.7]\n", r"does not see the board's centre"),
        ("[task]\nmax_press_failures = 0\n", r"\[task\].*max_press_failures must be >= 1"),
        ("[task]\nmin_valid_fraction = 0.0\n", r"min_valid_fraction must be in \(0, 1\]"),
        ("[task]\nmax_below_board_fraction = -0.5\n", r"max_below_board_fraction"),
        ("[task]\nstall_min_drop_m = -0.001\n", r"stall_min_drop_m must be >= 0"),
        ("[task]\ncalibration_file = 3\n", r"calibration_file: expected a string"),
        ("[faults]\ncamera_timeout = 1.5\n", r"\[faults\].*camera_timeout = 1.5 is a probability"),
        ("[faults]\npartial_frame_area = 0\n", r"partial_frame_area must be in"),
    ],
)
def test_impossible_stations_are_refused_in_one_line(tmp_path, text, match):
    p = tmp_path / "station.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        load_station(p)
    assert "\n" not in str(info.value) and str(p) in str(info.value)


def test_the_shipped_station_passes_the_view_checks():
    cfg = load_station(None)
    assert cfg.faults.active == () and cfg.task.max_press_failures == 1
