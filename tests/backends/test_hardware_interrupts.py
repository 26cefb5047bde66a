"""``pinsa run`` on hardware cut short: Ctrl-C mid-press, rosbridge lost, a check (issue 22).

As ``test_hardware_episode``: the CLI in its own process (roslibpy's reactor cannot restart), a
station file naming the Kinect (the fake pyk4a showing a recording of the simulated station: a
replayed camera never drives an arm that moves) and the Doosan behind the fake rosbridge.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from fake_rosbridge import Call, FakeRosbridge, Fault

from fakes import recorded_kinect

pytestmark = pytest.mark.usefixtures("need_gl")

#: ``pinsa`` as the console script runs it, with Ctrl-C's handler set: a process started from a
#: shell in the background inherits SIGINT ignored, and the test's SIGINT must reach it.
PINSA_WITH_CTRL_C = (
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from pinsa.cli import main; sys.exit(main(sys.argv[1:]))"
)
MOTIONS = ("motion/move_line", "motion/move_joint")


def _pinsa(
    tmp_path: Path, recording: Path, port: int, *argv: str
) -> tuple[list[str], dict[str, str]]:
    """The arguments (``{station}`` replaced by the station file) and the environment."""
    camera, env = recorded_kinect(recording)
    station = tmp_path / "station.toml"
    station.write_text(
        f"{camera}[camera.kinect]\nwarmup_frames = 0\n"
        f'[robot]\nbackend = "doosan"\n[robot.doosan]\nport = {port}\n'
        "connect_timeout_s = 5.0\nforce_poll_s = 0.005\n"
    )
    return [str(station) if a == "{station}" else a for a in argv], env


def _run_pinsa(
    tmp_path: Path, recording: Path, port: int, *argv: str, timeout_s: float = 120
) -> subprocess.CompletedProcess:
    """``pinsa ARGV`` in its own process on the fake Kinect and the fake Doosan at ``port``."""
    argv_, env = _pinsa(tmp_path, recording, port, *argv)
    return subprocess.run(
        [sys.executable, "-m", "pinsa.cli", *argv_],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env=env,
    )


def _run_argv(tmp_path: Path) -> list[str]:
    return ["run", "--station", "{station}", "--out", str(tmp_path / "run"), "--quiet"]


def _episode_json(tmp_path: Path) -> dict:
    path = tmp_path / "run" / "episode.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _descents(fake: FakeRosbridge) -> list[Call]:
    return [c for c in fake.calls_to("motion/move_line") if c.args.get("sync_type") == 1]


def test_ctrl_c_mid_press_writes_the_record_and_says_to_jog_the_arm_clear(tmp_path, recording):
    child: dict[str, subprocess.Popen] = {}
    sent = threading.Event()

    def on_call(call: Call) -> None:
        # Ctrl-C at the first force poll of the second press's descent: the hand is going down
        polling = call.service == "motion/check_motion"
        if polling and not sent.is_set() and len(_descents(fake)) == 2:
            sent.set()
            child["pinsa"].send_signal(signal.SIGINT)

    # slow enough that the interrupt lands in the descent even on a loaded machine (1.2 s)
    with FakeRosbridge(time_factor=0.6, on_call=on_call) as fake:
        argv, env = _pinsa(
            tmp_path, recording, fake.port, *_run_argv(tmp_path), "--max-presses", "3"
        )
        child["pinsa"] = subprocess.Popen(
            [sys.executable, "-c", PINSA_WITH_CTRL_C, *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        try:
            out, err = child["pinsa"].communicate(timeout=120)
        finally:
            child["pinsa"].kill()
    assert sent.is_set(), err
    assert child["pinsa"].returncode == 130, err  # interrupted, as any Ctrl-C
    doc = _episode_json(tmp_path)
    assert doc["outcome"] == "interrupted" and doc["presses"] == 2, doc.get("reason", err)
    presses = [p for s in doc["per_scan"] for p in s["presses"]]
    assert [p["ok"] for p in presses] == [True, False]
    stopped = "the arm was stopped mid-press (move_stop sent)"
    assert presses[1]["message"] == f"interrupted (Ctrl-C): {stopped}"
    assert doc["reason"].startswith("Ctrl-C during press 2 at (") and stopped in doc["reason"]
    assert "jog it clear (straight up, then Home) on the teach pendant" in doc["reason"]
    assert (tmp_path / "run" / "episode.png").stat().st_size > 10_000
    # the operator reads it on the terminal: the outcome line, the files, then the interrupt
    assert f"  outcome        interrupted ({doc['reason']})" in err
    assert f"wrote          {tmp_path / 'run' / 'episode.json'}" in err
    assert err.endswith("pinsa: interrupted\n") and "Traceback" not in err and out == ""
    # the arm was stopped on its way down, once, and nothing moved after
    services = fake.services()
    assert services.count("motion/move_stop") == 1
    stop = services.index("motion/move_stop")
    assert fake.calls.index(_descents(fake)[1]) < stop
    assert not [c for c in fake.calls[stop:] if c.service in MOTIONS]
    assert fake.robot.posx[2] > 20.0


def test_a_lost_rosbridge_is_one_line_without_library_tracebacks(tmp_path, recording):
    # rosbridge stopped mid-descent: a close frame, then nothing; no move_stop can be sent
    fault = Fault("aux_control/get_tool_force", "shutdown", nth=2)
    with FakeRosbridge(time_factor=0.3, faults=(fault,)) as fake:
        done = _run_pinsa(
            tmp_path, recording, fake.port, *_run_argv(tmp_path), "--max-presses", "3"
        )
    out = done.stdout + done.stderr
    doc = _episode_json(tmp_path)
    assert done.returncode == 12 and doc["outcome"] == "aborted", out
    assert "the arm may still be moving: stop it at the teach pendant" in doc["reason"]
    assert "the arm may still be moving: stop it at the teach pendant" in done.stderr
    # roslibpy's, twisted's and autobahn's tracebacks stay off the terminal
    for noise in ("Traceback", "autobahn", "Disconnected", "twisted", "while calling from thread"):
        assert noise not in out, out
    assert fake.calls_to("motion/move_stop") == []


def test_a_force_trip_says_where_the_hand_stopped_against_the_measured_dough(tmp_path, recording):
    # in real time: where the hand stops depends on the 5 ms force poll keeping up with the
    # descent, which a loaded machine's scheduling would not promise 20x faster
    with FakeRosbridge(time_factor=1.0, dough_stiffness_n_per_mm=8.0) as fake:
        done = _run_pinsa(
            tmp_path, recording, fake.port, *_run_argv(tmp_path), "--max-presses", "3"
        )
    doc = _episode_json(tmp_path)
    assert done.returncode == 12 and doc["outcome"] == "aborted", done.stderr
    reason = doc["reason"]
    # the fake dough's top is 30 mm, 8 N/mm: 80 N ten mm into it (less the poll's overshoot)
    height_mm = float(reason.split("with the TCP ")[1].split(" mm above the board")[0])
    top_mm = doc["per_scan"][0]["height_m"] * 1000
    assert 5.0 < height_mm < 21.0 < top_mm
    assert f"that is within the dough (measured H = {top_mm:.1f} mm)" in reason
    assert reason.endswith("the dough is stiffer than expected")


def test_station_check_says_it_sets_up_the_controller_before_it_does(tmp_path, recording):
    with FakeRosbridge(time_factor=0.02) as fake:
        done = _run_pinsa(
            tmp_path, recording, fake.port, "station", "--station", "{station}", "--check"
        )
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith(
        "pinsa station --check: connecting the robot (doosan) switches the robot to MANUAL mode, "
        "re-creates TCP 'pinsa_fingertip' and tool 'pinsa_hand' on the controller"
    )
    assert "AUTONOMOUS; it moves nothing" in done.stderr
    assert "robot (doosan)" in done.stdout and "STANDBY (1)" in done.stdout
    assert not [c for c in fake.calls if c.service in MOTIONS]
