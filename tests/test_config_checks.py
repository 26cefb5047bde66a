"""Station files that are only wrong as a whole (camera and board together; the arm, the board and
the camera at Home), sizes that would hang a run, and the new [task] and [faults] fields: one line
naming the file and the field."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from pinsa.cli import main
from pinsa.config import check_station_file, load_station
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


# issue 16, item 5: settings `pinsa station` accepted that then hung `run` or failed as
# something else; each is refused by load_station (no MuJoCo, no renderer) naming the setting
@pytest.mark.parametrize(
    ("text", "match"),
    [
        # a 1e8-hypothesis RANSAC allocates a (4000, 1e8) distance matrix every scan
        ("[perception]\nransac_iterations = 100000000\n", r"ransac_iterations x ransac_sample"),
        ("[perception]\nransac_sample = 10000000\n", r"ransac_iterations x ransac_sample"),
        ("[perception]\nransac_inlier_m = 0.5\n", r"ransac_inlier_m must be in \(0, 0.02\]"),
        # a 100000x100000 camera failed as a GL error when the renderer started
        (
            "[camera]\nwidth = 100000\nheight = 100000\n",
            r"\[camera\]: the image 100000x100000 is larger than the Azure Kinect's",
        ),
        ("[camera]\nfx = 5.0\n", r"fx = 5 px gives a 178.2 deg field of view"),
        ("[camera]\nfps = 0.0\n", r"fps 0.0 must be in \(0, 30\]"),
        ("[noise]\naverage_frames = 100000\n", r"average_frames must be in \[1, 30\]"),
        ("[robot]\npath_samples = 100000000\n", r"path_samples must be in \[2, 1000\]"),
        ("[dough]\nlump_count = 1000000000\n", r"\[dough\] lump_count = 1000000000 is more"),
        ("[dough]\nrelax_iterations = 100000\n", r"\[dough\] relax_iterations = 100000"),
        ("[dough]\ninitial_relax_iterations = 10000000\n", r"initial_relax_iterations"),
        (
            "[dough]\ncell_m = 0.0005\ngrid_extent_m = [-0.3, 0.3, -0.25, 0.25]\n",
            r"1200x1000 = 1200000 cells, more than 1000000",
        ),
        ("[dough]\ngrid_extent_m = [-0.4, 0.4, -0.2, 0.2]\n", r"extends beyond the board"),
        ("[board]\nsize_m = [100.0, 100.0]\n", r"\[board\]: size_m .* must be in \(0, 1.7\]"),
        # the ROI: absurd, past the board (the table and the robot taken for dough), too low
        (
            "[perception]\nroi_m = [-1e300, 1e300, -1e300, 1e300, -1e300, 1e300]\n",
            r"reaches more than 3 m from the board origin",
        ),
        (
            "[perception]\nroi_m = [-0.22, 0.22, -0.22, 0.22, -0.03, -0.01]\n",
            r"top zmax = -0.01 m is not above the board surface",
        ),
        (
            "[perception]\nroi_m = [-0.29, 0.29, -0.28, 0.28, -0.03, 0.15]\n",
            r"\[perception\] roi_m .* reaches past the board",
        ),
        (
            "[perception]\nroi_m = [-0.22, 0.22, -0.22, 0.22, -0.03, 0.05]\n",
            r"top zmax = 0.05 m would cut the dough: \[dough\] peak_m goes up to 0.06 m",
        ),
        # the workspace out of the arm's reach, or inside its minimum radius
        (
            "[board]\norigin_world_m = [0.75, 0.0, 0.0]\n",
            r"workspace_m corner \(\+0.190, -0.190\) m at the board surface is 0.959 m from the "
            r"robot base, beyond the arm's reach 0.85 m",
        ),
        (
            "[board]\norigin_world_m = [0.6, 0.0, 0.0]\n[robot]\napproach_height_m = 0.3\n",
            r"at the approach height 0.3 m is 0.866 m from the robot base",
        ),
        (
            "[board]\norigin_world_m = [0.2, 0.0, 0.0]\n",
            r"workspace_m comes 0.010 m from the robot's base axis .* minimum radius 0.15 m",
        ),
        # a Home with the arm in the camera's view failed as "centre the dough"
        (
            "[robot]\nhome_joints_deg = [0.0, 20.0, 100.0, 0.0, 60.0, 0.0]\n",
            r"home_joints_deg \[0.0, 20.0, 100.0, 0.0, 60.0, 0.0\] puts the arm in the camera's "
            r"view of the board ROI",
        ),
        (
            "[robot]\nhome_joints_deg = [-73.0, 20.0, 140.0, 74.0, 3.0, 29.0]\n",
            r"in the camera's view of the base marker",
        ),
    ],
)
def test_settings_that_would_hang_or_mislead_the_run_are_refused_on_load(tmp_path, text, match):
    p = tmp_path / "station.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        load_station(p)
    assert "\n" not in str(info.value) and str(p) in str(info.value)


def test_the_shipped_station_passes_the_whole_file_checks():
    cfg = load_station(None)
    check_station_file(cfg, "default station")
    # with margin: the arm at Home clears the ROI's image, the reach its limit
    assert cfg.robot.home_joints_deg == (0.0, -40.0, 132.0, 0.0, 88.0, 0.0)


@pytest.mark.parametrize("verb", ["station", "run", "bench", "collect"])
def test_every_verb_refuses_the_station_before_any_work(tmp_path, capsys, verb):
    p = tmp_path / "station.toml"
    p.write_text("[perception]\nransac_iterations = 100000000\n")
    out = {"run": ["--out", str(tmp_path / "r")], "bench": ["--out", str(tmp_path / "b")]}
    out["collect"] = ["--out", str(tmp_path / "d.h5")]
    t0 = time.perf_counter()
    assert main([verb, "--station", str(p), *out.get(verb, [])]) == 2
    assert time.perf_counter() - t0 < 10.0  # refused on load, not after a collection
    err = capsys.readouterr().err
    assert err.count("pinsa: error:") == 1 and "ransac_iterations" in err and str(p) in err


def test_an_unknown_mujoco_gl_is_one_line_naming_it_and_the_values(tmp_path):
    # MuJoCo raises at import on an unknown MUJOCO_GL: a traceback before the fix
    env = {**os.environ, "MUJOCO_GL": "nonsense", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "pinsa.cli", "run", "--out", str(tmp_path / "run")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("pinsa: error:")
    assert all(w in done.stderr for w in ("MUJOCO_GL='nonsense'", "egl", "osmesa", "glfw"))


def test_mujoco_gl_values_mujoco_takes_are_let_through():
    from pinsa.sim import check_mujoco_gl

    for value in (None, "", "egl", "EGL", " osmesa", "glfw", "glx", "disable"):
        check_mujoco_gl(value)
    with pytest.raises(ConfigError, match="MUJOCO_GL='eg l'"):
        check_mujoco_gl("eg l")
