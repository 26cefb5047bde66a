"""Every verb that writes checks its output path first: before a dataset is read, a dough pressed,
an episode run, a network trained or a camera opened (``pinsa.atomic.check_output_path``)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import pinsa.atomic
from pinsa.atomic import check_output_path
from pinsa.config import StationConfig
from pinsa.errors import InputError

sys.path.insert(0, str(Path(__file__).resolve().parent / "reliability"))
from disk_full import inject_os_error


def _probe_in(folder: Path):
    return lambda p: p.startswith(str(folder)) and "/.pinsa-probe-" in p


def _no_work(*_a, **_k):
    raise AssertionError("the work started before the output was checked")


@pytest.fixture
def unwritable(tmp_path, monkeypatch) -> Path:
    """A folder nothing can be created in (injected EACCES: the tests run as root, too)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    inject_os_error(monkeypatch, _probe_in(folder), errno.EACCES, at="open")
    return folder


@pytest.fixture
def read_only(tmp_path) -> Iterator[Path]:
    """A really read-only folder: a read-only tmpfs as root, else a folder without write bits."""
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
        return
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(folder)],
        capture_output=True,
        check=False,
    )
    if proc.returncode != 0:
        pytest.skip("root, but cannot mount a read-only tmpfs here; the injected cases cover it")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True, check=False)


# -- the check itself ----------------------------------------------------------------------------


def test_a_new_nested_output_is_fine_and_nothing_is_created(tmp_path):
    assert check_output_path(tmp_path / "a" / "b" / "d.h5") == tmp_path / "a" / "b" / "d.h5"
    assert check_output_path(tmp_path / "x" / "run", folder=True) == tmp_path / "x" / "run"
    assert list(tmp_path.iterdir()) == []  # the probe file is gone, no folder was made


def test_a_folder_where_a_file_goes_and_a_file_where_a_folder_goes(tmp_path):
    (tmp_path / "d.h5").mkdir()
    with pytest.raises(InputError, match=r"--out .*d\.h5: is a folder; give a file name such as"):
        check_output_path(tmp_path / "d.h5", example="data.h5")
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="exists and is not a folder"):
        check_output_path(tmp_path / "f", folder=True)
    with pytest.raises(InputError, match=r"f is a file, not a folder, so it cannot be created"):
        check_output_path(tmp_path / "f" / "sub" / "m.pt", flag="--model-out")


@pytest.mark.parametrize(
    ("code", "words"),
    [
        (errno.EACCES, "no permission to write in"),
        (errno.EROFS, "is on a read-only file system"),
        (errno.ENOSPC, "is full; free space"),
        (errno.EDQUOT, "disk quota exceeded"),
    ],
)
def test_a_folder_that_cannot_be_written_is_said_at_once(tmp_path, monkeypatch, code, words):
    inject_os_error(monkeypatch, _probe_in(tmp_path), code, at="open")
    with pytest.raises(InputError, match=words) as info:
        check_output_path(tmp_path / "new" / "d.h5", flag="--out")
    assert str(info.value).startswith(f"--out {tmp_path / 'new' / 'd.h5'}: ")
    assert list(tmp_path.iterdir()) == []


def test_a_disk_with_no_byte_left_fails_the_probe_write(tmp_path, monkeypatch):
    inject_os_error(monkeypatch, _probe_in(tmp_path), errno.ENOSPC, at="write")
    with pytest.raises(InputError, match="is full"):
        check_output_path(tmp_path / "run", folder=True)
    assert list(tmp_path.iterdir()) == []


def test_not_enough_space_for_the_estimate(tmp_path, monkeypatch):
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 300 << 10)
    check_output_path(tmp_path / "d.h5", needs_bytes=200 << 10)
    with pytest.raises(InputError, match=r"about 480 KiB needed, 300 KiB free\); free space or"):
        check_output_path(tmp_path / "d.h5", needs_bytes=480 << 10)


def test_a_really_read_only_folder(read_only):
    with pytest.raises(InputError, match=r"read-only file system|no permission"):
        check_output_path(read_only / "an", folder=True)


# -- each verb checks before its work (item 5) ---------------------------------------------------


def test_analyze_checks_before_reading_the_dataset(unwritable, monkeypatch, tmp_path):
    from pinsa.learning import analysis

    monkeypatch.setattr(analysis, "load_dataset", _no_work)
    with pytest.raises(InputError, match=r"--out .*ro/an: no permission to write in"):
        analysis.run_analyze(analysis.AnalyzeJob(tmp_path / "D.h5", unwritable / "an"))


def test_analyze_into_a_really_read_only_folder(read_only, monkeypatch, tmp_path):
    from pinsa.learning import analysis

    monkeypatch.setattr(analysis, "load_dataset", _no_work)
    with pytest.raises(InputError, match=r"read-only file system|no permission"):
        analysis.run_analyze(analysis.AnalyzeJob(tmp_path / "D.h5", read_only / "an"))


def test_train_checks_before_training(unwritable, monkeypatch, tmp_path):
    from pinsa.learning import train

    monkeypatch.setattr(train, "load_dataset", _no_work)
    with pytest.raises(InputError, match="no permission to write in"):
        train.run_train(train.TrainJob(tmp_path / "D.h5", unwritable / "m.pt", epochs=1))
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 1000)
    with pytest.raises(InputError, match="not enough free space"):
        train.run_train(train.TrainJob(tmp_path / "D.h5", tmp_path / "m.pt", epochs=1))


def test_run_checks_before_the_episode(unwritable, monkeypatch, tmp_path):
    from pinsa import run

    monkeypatch.setattr(run, "simulate_episode", _no_work)
    monkeypatch.setattr(run, "run_on_station", _no_work)
    with pytest.raises(InputError, match="no permission to write in"):
        run.run_flattening(run.RunJob(out_dir=unwritable / "run", max_presses=1))
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 1000)
    with pytest.raises(InputError, match=r"about 64 KiB needed, 1000 bytes free"):
        run.run_flattening(run.RunJob(out_dir=tmp_path / "run", max_presses=1))


def test_run_into_a_really_read_only_folder(read_only, monkeypatch):
    from pinsa import run

    monkeypatch.setattr(run, "simulate_episode", _no_work)
    with pytest.raises(InputError, match=r"read-only file system|no permission"):
        run.run_flattening(run.RunJob(out_dir=read_only / "run", max_presses=1))


def test_collect_checks_before_pressing(unwritable, monkeypatch, tmp_path):
    from pinsa.learning import collect

    monkeypatch.setitem(collect._PRESS_DOUGH, "model", _no_work)
    job = collect.CollectJob(out_path=unwritable / "d.h5", presses=5, backend="model")
    with pytest.raises(InputError, match="no permission to write in"):
        collect.run_collect(job)
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 100 << 10)
    job = collect.CollectJob(out_path=tmp_path / "d.h5", presses=30, backend="model")
    with pytest.raises(InputError, match=r"about 480 KiB needed, 100 KiB free"):
        collect.run_collect(job)
    assert list(tmp_path.iterdir()) == [unwritable]  # no parts folder either


@pytest.mark.parametrize("verb", ["capture", "calibrate", "record"])
def test_the_station_verbs_check_before_opening_the_camera(unwritable, monkeypatch, verb):
    from pinsa import hardware

    monkeypatch.setattr(hardware, "open_camera", _no_work)
    config = StationConfig()
    job = {
        "capture": lambda: hardware.capture_cloud(
            hardware.CaptureJob(config, unwritable / "c.npy")
        ),
        "calibrate": lambda: hardware.calibrate_station(
            hardware.CalibrateJob(config, unwritable / "cal.json")
        ),
        "record": lambda: hardware.record_station(
            hardware.RecordJob(config, unwritable / "r.npz", frames=3)
        ),
    }[verb]
    with pytest.raises(InputError, match="no permission to write in"):
        job()


def test_capture_and_record_need_room_for_their_frames(tmp_path, monkeypatch):
    from pinsa import hardware

    monkeypatch.setattr(hardware, "open_camera", _no_work)
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 1 << 20)
    config = StationConfig()
    # 640 x 576 pixels: a float32 cloud is 4.2 MiB; 100 frames of depth + IR are 105 MiB
    with pytest.raises(InputError, match=r"about 4\.2 MiB needed"):
        hardware.capture_cloud(hardware.CaptureJob(config, tmp_path / "c.npy"))
    with pytest.raises(InputError, match=r"about 105\.5 MiB needed"):
        hardware.record_station(hardware.RecordJob(config, tmp_path / "r.npz", frames=100))
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 1 << 40)
    (tmp_path / "ir.png").mkdir()
    with pytest.raises(InputError, match=r"--ir .*ir\.png: is a folder"):
        hardware.capture_cloud(hardware.CaptureJob(config, tmp_path / "c.npy", tmp_path / "ir.png"))
