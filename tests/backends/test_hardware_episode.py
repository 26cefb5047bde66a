"""``pinsa run`` on a hardware station: the Kinect showing a recording, the Doosan behind rosbridge.

The episode runs in its own process (roslibpy's reactor cannot restart), exactly as a user runs
it: the CLI, a station file naming ``kinect`` and ``doosan``, the fake pyk4a playing a recording
of the simulated station (a replayed camera never drives a moving arm, so the live camera's
backend does here) and the fake robot on 127.0.0.1.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fake_rosbridge import FakeRosbridge, Fault

from fakes import recorded_kinect

pytestmark = pytest.mark.usefixtures("need_gl")


def _run(tmp_path: Path, recording: Path, port: int, *extra: str) -> tuple[int, dict, str]:
    station = tmp_path / "station.toml"
    camera, env = recorded_kinect(recording)
    station.write_text(
        f'{camera}[robot]\nbackend = "doosan"\n[robot.doosan]\nport = {port}\n'
        "connect_timeout_s = 5.0\nforce_poll_s = 0.005\n"
    )
    out = tmp_path / "run"
    argv = ["run", "--station", str(station), "--out", str(out), "--quiet", *extra]
    done = subprocess.run(
        [sys.executable, "-m", "pinsa.cli", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    doc = json.loads((out / "episode.json").read_text()) if (out / "episode.json").exists() else {}
    return done.returncode, doc, done.stdout + done.stderr


def test_a_short_episode_on_the_live_camera_presses_the_fake_doosan_and_ends_home(
    tmp_path, recording
):
    with FakeRosbridge(time_factor=0.02) as fake:
        rc, doc, out = _run(tmp_path, recording, fake.port, "--max-presses", "2")
    assert rc == 0, out
    # the recording does not change, so the press budget ends it
    assert doc["outcome"] == "max_presses" and doc["presses"] == 2, doc["reason"]
    assert doc["station"] == "camera kinect, robot doosan" and "truth" not in doc
    assert "wall clock" in out
    services = [c.service for c in fake.calls]
    descents = [c for c in fake.calls_to("motion/move_line") if c.args["sync_type"] == 1]
    assert len(descents) == 2 and services.count("motion/move_joint") == 3  # Home per scan
    assert services[-1] == "motion/move_joint" and "motion/move_stop" not in services
    # the presses went where the loop planned them, in the robot's millimetres
    planned = [p["xy_m"] for s in doc["per_scan"] for p in s["presses"]]
    board = np.asarray(doc["calibration"]["T_world_camera"]) @ np.linalg.inv(
        np.asarray(doc["calibration"]["T_board_camera"])
    )
    for xy, call in zip(planned, descents, strict=True):
        world_mm = 1000 * (board @ [xy[0], xy[1], 0.0, 1.0])[:3]
        assert np.allclose(call.args["pos"][:3], world_mm, atol=1e-3)


@pytest.mark.parametrize(
    ("server", "reason"),
    [
        ({"faults": (Fault("motion/move_line", "result_false", nth=2),)}, "motion/move_line"),
        # in real time: where the hand stops depends on the 5 ms force poll keeping up with the
        # descent, which a loaded machine's scheduling would not promise 20x faster
        ({"dough_stiffness_n_per_mm": 8.0, "time_factor": 1.0}, "stiffer than expected"),
        ({"robot_state": 5}, "SAFE_STOP"),
    ],
    ids=["refused-descent", "stiff-dough", "safe-stop"],
)
def test_a_hardware_fault_ends_the_run_aborted_with_the_reason_and_nothing_after(
    tmp_path, recording, server, reason
):
    with FakeRosbridge(**{"time_factor": 0.02, **server}) as fake:
        rc, doc, out = _run(tmp_path, recording, fake.port, "--max-presses", "3")
    services = [c.service for c in fake.calls]
    if server.get("robot_state") == 5:  # refused before anything: no episode
        assert rc == 5 and reason in out and "Traceback" not in out
        assert services == ["system/get_robot_state"] and doc == {}
        return
    assert rc == 12, out  # aborted: a script can tell
    assert doc["outcome"] == "aborted" and reason in doc["reason"]
    assert "motion/move_stop" in services
    stop = services.index("motion/move_stop")
    descents = [c for c in fake.calls[stop:] if c.service == "motion/move_line"]
    assert all(c.args["sync_type"] == 0 for c in descents)  # nothing pressed after the fault
    assert doc["presses"] == 1
