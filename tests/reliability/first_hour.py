"""RELIABILITY.md section 7: what a station owner and a researcher hit in their first hour.

Each case of issue 22 has tests that fail without its fix; this runs them (pytest, in its own
process, a JUnit report read back) and writes a row per case: what the station does now, the
tests, and how many of them passed here. A failed test is a row that did not hold.
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]

#: (case, what happens now, the tests that show it: files or file::test, relative to tests/)
CASES: list[tuple[str, str, list[str]]] = [
    (
        "the golden runs on another CPU",
        "decisions compared exactly, floats within stated tolerances, the first divergence "
        "named; a 1e-12 m dough or a one-ulp frame passes, spring-back +1e-3 or a press moved "
        "one cell fails",
        ["test_golden.py"],
    ),
    (
        "an output over a file of another kind, or over the command's input",
        "refused before any work, one line; `--force` replaces another kind, never an input; "
        "a bench journal only with `--resume`/`--force`, and a forced bench leaves no stale "
        "figures",
        ["test_outputs.py"],
    ),
    (
        "a replayed camera with the Doosan",
        "refused before anything opens (run and `station --check`): replay is for dry runs",
        ["backends/test_factory_and_dry_run.py::test_a_replayed_camera_never_drives_a_moving_arm"],
    ),
    (
        "`collect` on a hardware station",
        "asks for a fresh dough before each dough on the terminal and records who said so; no "
        "terminal or a dry-run robot is refused at once (exit 2)",
        ["learning/test_collect_operator.py"],
    ),
    (
        "a reward that pays for failing",
        "a non-flat end returns -(N+1) C, below any flat episode's >= -N C, on every world with "
        "Greedy, random and pressing-air policies; NaN actions and steps after the end refused "
        "alike in both envs",
        ["test_gym_reward.py"],
    ),
    (
        "the README's truth",
        "the default flat rule is the code's; H's error quoted once with its source; every "
        "cited benchmark has its BENCHMARKS.md section",
        ["test_readme.py"],
    ),
    (
        "Ctrl-C during a press on hardware",
        "the arm stopped, `episode.json` and `.png` written with every press (the cut one "
        "marked), the message says to jog the arm clear; exit 130",
        [
            "backends/test_hardware_interrupts.py::"
            "test_ctrl_c_mid_press_writes_the_record_and_says_to_jog_the_arm_clear",
            "test_loop_interrupts.py",
            "backends/test_doosan.py::test_ctrl_c_during_a_motion_stops_the_arm_and_latches",
        ],
    ),
    (
        "rosbridge lost mid-motion",
        "one line: the arm may still be moving, stop it at the teach pendant; no library "
        "traceback on the terminal",
        [
            "backends/test_doosan.py::"
            "test_a_lost_rosbridge_mid_descent_says_the_arm_may_still_be_moving",
            "backends/test_hardware_interrupts.py::"
            "test_a_lost_rosbridge_is_one_line_without_library_tracebacks",
        ],
    ),
    (
        "`fit` on too little data",
        "warns below the measured minimum (stderr and report); the held-out comparison has a "
        "paired bootstrap interval and says better only when it excludes zero",
        ["learning/test_fit_significance.py"],
    ),
    (
        "relative paths in a station file",
        "resolved against the file's folder; messages name the resolved path",
        ["test_outputs.py::test_relative_paths_in_a_station_file_are_the_files_folder"],
    ),
    (
        "a camera lost mid-episode",
        "the reason ends with the device's own error; retries 0.25 s doubling to 2 s on the "
        "wall clock",
        [
            "backends/test_kinect.py::"
            "test_a_kinect_lost_mid_episode_ends_it_with_the_devices_cause_after_spaced_retries",
        ],
    ),
    (
        "a TCP offset behind the flange or shorter than the hand",
        "refused when the station file loads, naming the file and key",
        ["station/test_tcp_offset.py"],
    ),
    (
        "a force trip",
        "says how high above the board the hand stopped and what it met (the dough, "
        "something above it, the board)",
        [
            "backends/test_hardware_interrupts.py::"
            "test_a_force_trip_says_where_the_hand_stopped_against_the_measured_dough",
        ],
    ),
    (
        "`--world` on hardware, `--dough-model` no strategy reads",
        "refused before anything opens, one line",
        ["test_first_hour.py"],
    ),
    (
        "`station --check` on a Doosan",
        "says first that it switches modes and re-creates the TCP and tool",
        ["station/test_station_check.py"],
    ),
]


def _node(spec: str) -> str:
    return str(TESTS / spec)


def run_cases(folder: Path) -> tuple[list[str], int, int]:
    """Run every case's tests; return the table's rows, the cases that held, and all cases."""
    report = folder / "first_hour.xml"
    specs = sorted({s for _, _, tests in CASES for s in tests})
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-n",
            "2",
            f"--junitxml={report}",
            *(_node(s) for s in specs),
        ],
        cwd=TESTS.parent,
        env=env,
        capture_output=True,
        timeout=1800,
    )
    results: list[tuple[str, str, bool]] = []  # (file, name, passed)
    for case in ET.parse(report).getroot().iter("testcase"):
        failed = any(case.find(tag) is not None for tag in ("failure", "error"))
        if case.find("skipped") is not None:
            continue
        # tests.backends.test_doosan -> backends/test_doosan.py, as CASES names it
        file = case.get("classname", "").removeprefix("tests.").replace(".", "/") + ".py"
        results.append((file, case.get("name", ""), not failed))
    rows, held = [], 0
    for name, what, tests in CASES:
        mine = [
            r
            for r in results
            for spec in tests
            if r[0] == spec.split("::")[0]
            and ("::" not in spec or r[1].split("[")[0] == spec.split("::")[1])
        ]
        passed = sum(ok for _, _, ok in mine)
        ok = bool(mine) and passed == len(mine)
        held += ok
        files = ", ".join(f"`tests/{s.split('::')[0]}`" for s in dict.fromkeys(tests))
        rows.append(
            f"| {name} | {what} | {files} | {passed} of {len(mine)} | {'yes' if ok else 'NO'} |"
        )
    return rows, held, len(CASES)
