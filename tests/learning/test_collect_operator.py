"""``pinsa collect`` on a hardware station: a fresh dough per dough id, confirmed by the operator.

The station file names the Kinect and the Doosan; the doughs are pressed by the dough
model in place of the station (``_PRESS_DOUGH``), and ``open_station`` fails if anything reaches
it, so these tests check the collection's logic around the station: when it asks, what it
records, when it refuses. One test drives the real thing: the CLI in its own process on a pseudo
terminal, the fake Kinect showing a recording and the fake rosbridge Doosan.
"""

from __future__ import annotations

import getpass
import io
import json
import os
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
import pytest

from fakes import recorded_kinect
from pinsa.cli import main
from pinsa.errors import InputError
from pinsa.learning import collect
from pinsa.learning.collect import CollectJob, parts_dir_for, run_collect
from pinsa.learning.dataset import load_dataset

BACKEND_TESTS = Path(__file__).parents[1] / "backends"


class Operator(io.StringIO):
    """stdin on a terminal with the operator's answers scripted; ``KeyboardInterrupt`` is Ctrl-C.

    After the last answer it reads as end of input, as a closed terminal does.
    """

    def __init__(self, *answers: str | type[KeyboardInterrupt]) -> None:
        super().__init__()
        self.answers = list(answers)
        self.asked = 0

    def isatty(self) -> bool:
        return True

    def readline(self, size: int | None = -1) -> str:
        self.asked += 1
        if not self.answers:
            return ""
        answer = self.answers.pop(0)
        if answer is KeyboardInterrupt:
            raise KeyboardInterrupt
        return f"{answer}\n"


def _station_file(tmp_path: Path, robot: str = "doosan", camera: str = "kinect") -> Path:
    path = tmp_path / "station.toml"
    cam = f'backend = "{camera}"\n'
    if camera == "replay":
        cam += f'replay_path = "{tmp_path / "rec.npz"}"\n'
    path.write_text(f'[camera]\n{cam}[robot]\nbackend = "{robot}"\n')
    return path


@pytest.fixture
def nothing_opens(monkeypatch):
    """Fail the test if the collection reaches a station other than the dough model's."""
    open_station = collect.open_station

    def refuse(config, *args, **kwargs):
        if config.camera.backend != "model":  # the model station stands in for the hardware
            raise AssertionError("a station was opened")
        return open_station(config, *args, **kwargs)

    monkeypatch.setattr(collect, "open_station", refuse)


@pytest.fixture
def hardware(tmp_path, monkeypatch, nothing_opens) -> Path:
    """A Kinect + Doosan station file; its doughs pressed by the dough model instead."""
    monkeypatch.setitem(collect._PRESS_DOUGH, "station", collect.press_dough_on_model)
    return _station_file(tmp_path)


def _job(station: Path, out: Path, presses: int = 400, **kw) -> CollectJob:
    return CollectJob(out_path=out, presses=presses, seed=3, station_path=station, **kw)


def _fresh(path: Path) -> list[dict]:
    ds = load_dataset(path)
    return [json.loads(ds.fresh_of(d)) for d in range(ds.n_doughs)]


@pytest.mark.parametrize("camera", ["sim", "replay"])
def test_a_dry_run_robot_is_refused_before_anything_opens(tmp_path, capsys, camera, nothing_opens):
    station = _station_file(tmp_path, robot="none", camera=camera)
    out = tmp_path / "d.h5"
    assert main(["collect", "--station", str(station), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert '[robot] backend = "none", a dry run that never presses' in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["station.toml"]


def test_no_terminal_is_refused_before_anything_opens_and_says_how_to_go_on(
    tmp_path, capsys, monkeypatch, hardware
):
    monkeypatch.setattr(sys, "stdin", io.StringIO("ab\n"))  # piped: not a terminal
    out = tmp_path / "d.h5"
    assert main(["collect", "--station", str(hardware), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "stdin is not one: run it in a terminal" in err
    assert "--fresh-dough-confirmed-by NAME" in err and "--one-dough" in err
    assert not out.exists() and not parts_dir_for(out).exists()


def test_the_operator_confirms_every_dough_and_the_dataset_records_who_and_when(
    tmp_path, capsys, monkeypatch, hardware
):
    # an empty answer asks again; "y" confirms as the OS user; end of input stops
    operator = Operator("ab", "", "y", "Carla Rossi")
    monkeypatch.setattr(sys, "stdin", operator)
    before = datetime.now().astimezone()
    res = run_collect(_job(hardware, tmp_path / "d.h5"))
    err = capsys.readouterr().err
    assert err.count("Place a FRESH dough") == 4 and operator.asked == 5
    assert res.n_doughs == 3 and res.new_doughs == 3
    fresh = _fresh(tmp_path / "d.h5")
    assert [f["by"] for f in fresh] == ["ab", getpass.getuser(), "Carla Rossi"]
    assert [f["answer"] for f in fresh] == ["ab", "y", "Carla Rossi"]
    assert {f["how"] for f in fresh} == {"terminal"} and {f["os_user"] for f in fresh} == {
        getpass.getuser()
    }
    for f in fresh:
        at = datetime.fromisoformat(f["at"])
        assert at.utcoffset() is not None and before.replace(microsecond=0) <= at
    assert any("stopped by the operator before dough 3" in n for n in res.notes)


@pytest.mark.parametrize("stop", ["n", "eof", "ctrl-c"])
def test_a_no_at_the_prompt_ends_cleanly_keeping_the_doughs_and_resume_extends(
    tmp_path, monkeypatch, hardware, stop
):
    answers: dict[str, tuple] = {
        "n": ("ab", "n"),
        "eof": ("ab",),
        "ctrl-c": ("ab", KeyboardInterrupt),
    }
    monkeypatch.setattr(sys, "stdin", Operator(*answers[stop]))
    out = tmp_path / "d.h5"
    first = run_collect(_job(hardware, out))
    assert first.n_doughs == 1 and first.n_samples > 0
    assert not parts_dir_for(out).exists()  # written as the dataset, nothing left to resume
    kept = load_dataset(out)
    assert [f["by"] for f in _fresh(out)] == ["ab"]
    # the same command with --resume asks for the next dough and keeps the first as it was
    monkeypatch.setattr(sys, "stdin", Operator("cd", "n"))
    again = run_collect(_job(hardware, out, resume=True))
    assert again.resumed_samples == first.n_samples and again.n_doughs == 2
    grown = load_dataset(out)
    assert [f["by"] for f in _fresh(out)] == ["ab", "cd"]
    n = kept.n_samples
    np.testing.assert_array_equal(grown.press_xy_m[:n], kept.press_xy_m)
    assert grown.dough_ids.tolist() == [0, 1]


def test_a_no_before_the_first_dough_writes_nothing_and_leaves_an_old_dataset(
    tmp_path, monkeypatch, hardware
):
    out = tmp_path / "d.h5"
    monkeypatch.setattr(sys, "stdin", Operator("n"))
    res = run_collect(_job(hardware, out))
    assert not out.exists() and not parts_dir_for(out).exists()
    assert any("nothing collected" in n for n in res.notes)
    monkeypatch.setattr(sys, "stdin", Operator("ab", "n"))
    run_collect(_job(hardware, out))
    image = out.read_bytes()
    monkeypatch.setattr(sys, "stdin", Operator("n"))
    run_collect(_job(hardware, out))  # a new collection over it, stopped at once
    assert out.read_bytes() == image and not parts_dir_for(out).exists()


def test_fresh_dough_confirmed_by_presses_one_dough_per_run_without_a_terminal(
    tmp_path, monkeypatch, hardware
):
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))
    out = tmp_path / "d.h5"
    res = run_collect(_job(hardware, out, fresh_dough_confirmed_by=" Anna B "))
    assert res.n_doughs == 1 and any("--resume" in n for n in res.notes)
    run_collect(_job(hardware, out, resume=True, fresh_dough_confirmed_by="cd"))
    fresh = _fresh(out)
    assert [(f["how"], f["by"]) for f in fresh] == [
        ("--fresh-dough-confirmed-by", "Anna B"),
        ("--fresh-dough-confirmed-by", "cd"),
    ]
    assert load_dataset(out).dough_ids.tolist() == [0, 1]


def test_one_dough_is_one_dough_id_and_is_not_added_to_other_doughs(
    tmp_path, monkeypatch, hardware
):
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))
    out = tmp_path / "d.h5"
    res = run_collect(_job(hardware, out, one_dough=True))
    ds = load_dataset(out)
    assert res.n_doughs == 1 and ds.dough_ids.tolist() == [0] and set(ds.dough_id) == {0}
    assert _fresh(out)[0]["how"] == "--one-dough" and _fresh(out)[0]["by"] == getpass.getuser()
    # resumed, its one dough is there already: nothing is added
    image = out.read_bytes()
    assert run_collect(_job(hardware, out, resume=True, one_dough=True)).new_doughs == 0
    assert out.read_bytes() == image
    # over doughs confirmed fresh one by one, --one-dough cannot say which dough it presses
    monkeypatch.setattr(sys, "stdin", Operator("ab", "n"))
    fresh = tmp_path / "fresh.h5"
    run_collect(_job(hardware, fresh))
    with pytest.raises(InputError, match="already holds 1 dough"):
        run_collect(_job(hardware, fresh, resume=True, one_dough=True))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--one-dough"], "is for a hardware station"),
        (["--fresh-dough-confirmed-by", "ab"], "is for a hardware station"),
        (["--fresh-dough-confirmed-by", " "], "the operator's name or initials"),
    ],
)
def test_declarations_are_refused_where_they_mean_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "d.h5"
    assert main(["collect", "--out", str(out), "--quiet", "--presses", "5", *argv]) == 2
    assert message in capsys.readouterr().err and not out.exists()


def test_the_simulated_path_records_simulated_and_an_older_file_still_loads(tmp_path):
    out = tmp_path / "d.h5"
    run_collect(CollectJob(out_path=out, presses=30, seed=3, backend="model"))
    assert {f["how"] for f in _fresh(out)} == {"model"}
    ds = load_dataset(out)
    # a file from before the field: no doughs/fresh_dough, no fresh_dough_sha256
    old = tmp_path / "old.h5"
    old.write_bytes(out.read_bytes())
    with h5py.File(old, "a") as f:
        del f["doughs/fresh_dough"]
        del f.attrs["fresh_dough_sha256"]
    back = load_dataset(old)
    assert back.checksum() == ds.checksum() and back.to_records()[0].fresh_dough == ""
    # a changed entry is corruption, reported as such
    with h5py.File(old, "a") as f:
        f.create_dataset(
            "doughs/fresh_dough",
            data=np.array(['{"how": "forged"}'] * ds.n_doughs, dtype=object),
            dtype=h5py.string_dtype(),
        )
        f.attrs["fresh_dough_sha256"] = ds.fresh_checksum()
    with pytest.raises(InputError, match="fresh_dough checksum mismatch"):
        load_dataset(old)


def _read_until(fd: int, text: bytes, process: subprocess.Popen, timeout_s: float = 120) -> bytes:
    """What the terminal shows until ``text`` appears (or the process ends, or the time is up)."""
    seen = b""
    end = time.monotonic() + timeout_s
    os.set_blocking(fd, False)
    while text not in seen and time.monotonic() < end:
        try:
            seen += os.read(fd, 4096)
        except BlockingIOError:
            if process.poll() is not None:
                break
            time.sleep(0.05)
        except OSError:  # the terminal closed with the process
            break
    return seen


@pytest.mark.usefixtures("need_gl")
def test_on_the_fake_kinect_and_the_fake_doosan_the_cli_asks_on_its_terminal(
    tmp_path, recording, monkeypatch
):
    monkeypatch.syspath_prepend(str(BACKEND_TESTS))
    from fake_rosbridge import FakeRosbridge

    # the live camera (a replayed one never drives a moving arm), showing the recording
    camera, env = recorded_kinect(recording)

    out = tmp_path / "d.h5"
    with FakeRosbridge(time_factor=0.02) as fake:
        station = tmp_path / "station.toml"
        # the recording never changes: two scans without a drop end each dough after one press
        station.write_text(
            f'{camera}[robot]\nbackend = "doosan"\n[robot.doosan]\nport = {fake.port}\n'
            "connect_timeout_s = 5.0\nforce_poll_s = 0.005\n[task]\nstall_scans = 2\n"
        )
        primary, secondary = os.openpty()
        argv = ["collect", "--station", str(station), "--out", str(out), "--presses", "10"]
        process = subprocess.Popen(
            [sys.executable, "-m", "pinsa.cli", *argv, "--quiet"],
            stdin=secondary,
            stdout=secondary,
            stderr=secondary,
            env=env,
        )
        os.close(secondary)
        try:
            shown = b""
            for answer in (b"ab\n", b"cd\n", b"n\n"):
                shown += _read_until(primary, b"'n': stop", process)
                os.write(primary, answer)
            process.wait(timeout=120)
            shown += _read_until(primary, b"presses on", process, timeout_s=5)
        finally:
            if process.poll() is None:
                process.kill()
            os.close(primary)
    text = shown.decode(errors="replace")
    assert process.returncode == 0, text
    assert text.count("Place a FRESH dough") == 3 and "stopped by the operator" in text
    ds = load_dataset(out)
    assert ds.n_doughs == 2 and ds.n_samples == 2 and set(ds.dough_end_reason) == {"stalled"}
    assert [json.loads(ds.fresh_of(d))["by"] for d in range(2)] == ["ab", "cd"]
    # both doughs pressed on the arm: one descent each
    assert len([c for c in fake.calls_to("motion/move_line") if c.args["sync_type"] == 1]) == 2
