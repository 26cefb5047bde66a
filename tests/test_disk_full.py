"""A full disk (and a quota, a read-only mount, no permission) is one line, with nothing lost.

Every case runs with an injected error (``os.write``/``os.fsync``/``os.open`` fail for the files
under test), and the HDF5 and CLI cases also on a real 1 MiB tmpfs where one can be mounted (root;
they skip elsewhere). The files written get the mode the umask gives, like any new file.
"""

from __future__ import annotations

import errno
import hashlib
import os
import re
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pinsa.atomic
from pinsa.atomic import (
    json_bytes,
    replaced_atomically,
    write_bytes_atomic,
    write_files_atomic,
    write_json_atomic,
)
from pinsa.errors import InputError
from pinsa.learning.collect import CollectJob, run_collect
from pinsa.learning.dataset import load_dataset, write_dataset

sys.path.insert(0, str(Path(__file__).resolve().parent / "reliability"))
from disk_full import fill, full_tmpfs, inject_os_error, leftovers

SRC = Path(__file__).resolve().parents[1] / "src"


def _temp_of(name: str, under: Path):
    """Matches the writer's temporary file for target ``name`` under ``under``."""
    return lambda p: p.startswith(str(under)) and f"/.{name}." in p and p.endswith(".tmp")


def _everything(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir())


@pytest.fixture
def plenty_of_space(monkeypatch):
    """The writer's free-space check passes: the injected error comes from the write itself."""
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 1 << 40)


@pytest.fixture
def tiny_dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    run_collect(CollectJob(out_path=path, presses=5, seed=2, backend="model"))
    return path


# -- the writer ----------------------------------------------------------------------------------


@pytest.mark.parametrize("at", ["write", "fsync"])
def test_disk_full_is_one_line_and_the_old_file_stays(tmp_path, monkeypatch, plenty_of_space, at):
    target = tmp_path / "x.json"
    target.write_bytes(b"old\n")
    hit = inject_os_error(monkeypatch, _temp_of("x.json", tmp_path), errno.ENOSPC, at=at)
    with pytest.raises(InputError) as info:
        write_json_atomic(target, {"k": list(range(100))})
    message = str(info.value)
    assert hit, "the injected error was not reached"
    assert message.startswith(f"disk full while writing {target} (")
    assert "needed" in message and "free space or choose another --out" in message
    assert message.endswith("nothing was changed") and "\n" not in message
    assert target.read_bytes() == b"old\n"
    assert _everything(tmp_path) == ["x.json"]  # no temporary file


@pytest.mark.parametrize(
    ("code", "words"),
    [
        (errno.ENOSPC, "disk full while writing"),
        (errno.EDQUOT, "disk quota exceeded while writing"),
        (errno.EROFS, "read-only file system; choose another --out"),
        (errno.EACCES, "no permission to write in"),
        (errno.EPERM, "no permission to write in"),
    ],
)
def test_each_disk_error_says_what_happened_and_what_to_do(tmp_path, monkeypatch, code, words):
    target = tmp_path / "sub" / "x.bin"
    # the temporary file cannot even be created (a read-only mount, a folder of someone else)
    inject_os_error(monkeypatch, _temp_of("x.bin", tmp_path), code, at="open")
    with pytest.raises(InputError, match="nothing was changed") as info:
        write_bytes_atomic(target, b"data")
    assert words in str(info.value) and str(target) in str(info.value)
    assert "choose another --out" in str(info.value)
    assert _everything(tmp_path) == []  # the folder it created for the file is gone again


def test_not_enough_free_space_is_refused_before_writing(tmp_path, monkeypatch):
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 1000)
    target = tmp_path / "x.bin"
    target.write_bytes(b"old")
    with pytest.raises(InputError, match=r"disk full while writing .*\(4 KiB needed, 1000 bytes"):
        write_bytes_atomic(target, bytes(4096))
    assert target.read_bytes() == b"old" and _everything(tmp_path) == ["x.bin"]


def test_a_library_writing_into_a_full_disk(tmp_path, monkeypatch, plenty_of_space):
    """``replaced_atomically`` with a writer of its own (numpy here): its OSError is one line."""
    target = tmp_path / "c.npy"
    np.save(target, np.zeros(3))
    before = target.read_bytes()
    with (
        pytest.raises(InputError, match="disk full while writing"),
        replaced_atomically(target) as tmp,
        open(tmp, "wb") as f,
    ):
        np.save(f, np.ones(10))
        raise OSError(errno.ENOSPC, "No space left on device")  # as a full disk raises it
    assert target.read_bytes() == before and _everything(tmp_path) == ["c.npy"]


def test_other_errors_keep_their_type_and_remove_the_temp(tmp_path):
    with pytest.raises(ValueError), replaced_atomically(tmp_path / "x") as tmp:
        tmp.write_bytes(b"half")
        raise ValueError("a bug, not the disk")
    assert _everything(tmp_path) == []


def test_several_files_land_together_or_none_changes(tmp_path, monkeypatch, plenty_of_space):
    a, b = tmp_path / "episode.json", tmp_path / "episode.png"
    a.write_bytes(b"old a")
    b.write_bytes(b"old b")
    inject_os_error(monkeypatch, _temp_of("episode.png", tmp_path))
    with pytest.raises(InputError, match=f"disk full while writing {re.escape(str(b))} ") as info:
        write_files_atomic({a: b"new a", b: b"new b" * 1000})
    assert "nothing was changed" in str(info.value)
    assert a.read_bytes() == b"old a" and b.read_bytes() == b"old b"
    assert _everything(tmp_path) == ["episode.json", "episode.png"]
    monkeypatch.undo()
    write_files_atomic({a: b"new a", b: b"new b"})
    assert a.read_bytes() == b"new a" and b.read_bytes() == b"new b"
    assert _everything(tmp_path) == ["episode.json", "episode.png"]


def test_several_files_that_do_not_fit_are_refused_before_writing(tmp_path, monkeypatch):
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 5000)
    files = {
        tmp_path / "run" / "episode.json": bytes(3000),
        tmp_path / "run" / "episode.png": bytes(3000),
    }
    with pytest.raises(InputError, match=r"episode.json and .*episode.png \(6 KiB needed"):
        write_files_atomic(files)
    assert _everything(tmp_path) == []


# -- permissions (item 4) ------------------------------------------------------------------------


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_get_the_mode_the_umask_gives(tmp_path, tiny_dataset, umask):
    old = os.umask(umask)
    try:
        plain = tmp_path / "plain"
        plain.write_bytes(b"")  # what any new file gets
        write_bytes_atomic(tmp_path / "a.bin", b"x")
        write_json_atomic(tmp_path / "b.json", {})
        write_files_atomic({tmp_path / "c.png": b"p", tmp_path / "d.json": json_bytes({})})
        write_dataset(tmp_path / "e.h5", load_dataset(tiny_dataset))
        with replaced_atomically(tmp_path / "f.npy") as tmp, open(tmp, "wb") as f:
            np.save(f, np.zeros(2))
    finally:
        os.umask(old)
    expected = 0o666 & ~umask
    assert stat.S_IMODE(plain.stat().st_mode) == expected
    for name in ("a.bin", "b.json", "c.png", "d.json", "e.h5", "f.npy"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == expected, name


# -- HDF5: the segmentation fault ----------------------------------------------------------------


def test_a_dataset_write_into_a_full_disk_is_one_line(
    tmp_path, tiny_dataset, monkeypatch, plenty_of_space
):
    target = tmp_path / "d.h5"
    target.write_bytes(tiny_dataset.read_bytes())
    before = load_dataset(target).checksum()
    hit = inject_os_error(monkeypatch, _temp_of("d.h5", tmp_path))
    with pytest.raises(InputError, match=f"disk full while writing {re.escape(str(target))} "):
        write_dataset(target, load_dataset(tiny_dataset))
    assert hit  # HDF5 itself never writes to the disk: the bytes go through pinsa.atomic
    assert load_dataset(target).checksum() == before
    assert _everything(tmp_path) == ["d.h5"]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


_COLLECT = textwrap.dedent(
    """
    import sys
    from pinsa.errors import PinsaError
    from pinsa.learning.collect import CollectJob, run_collect
    try:
        run_collect(CollectJob(out_path=sys.argv[1], presses=10, seed=3, backend="model"))
    except PinsaError as exc:
        print(f"pinsa: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    """
)


def test_collect_on_a_real_full_tmpfs_is_a_clean_error_not_a_segfault(tmp_path, tiny_dataset):
    """Before: exit 139 from HDF5 on the full disk, and a temporary file left behind."""
    with full_tmpfs(tmp_path, None) as full:
        if full is None:
            pytest.skip("cannot mount a tmpfs here (not root); the injected case covers it")
        old = full / "d.h5"
        old.write_bytes(tiny_dataset.read_bytes())
        fill(full, 300 << 10)  # room for the check (10 presses), not for the first dough
        before = _sha(old)
        proc = subprocess.run(
            [sys.executable, "-c", _COLLECT, str(old)],
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": str(SRC)},
            check=False,
            timeout=120,
        )
        assert proc.returncode == 2, proc.stderr[-2000:]
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
        assert "disk full while writing" in proc.stderr and "nothing was changed" in proc.stderr
        assert leftovers(full) == ["d.h5"] and _sha(old) == before


@pytest.mark.parametrize(
    ("argv", "free", "words"),
    [
        (["collect", "--presses", "30", "--quiet", "--out", "{FULL}/d.h5"], 300 << 10, "480 KiB"),
        (["run", "--quiet", "--out", "{FULL}/run"], 32 << 10, "64 KiB needed"),
    ],
    ids=["collect", "run"],
)
def test_the_cli_on_a_real_full_tmpfs_refuses_before_any_work(tmp_path, argv, free, words):
    with full_tmpfs(tmp_path, free) as full:
        if full is None:
            pytest.skip("cannot mount a tmpfs here (not root); test_output_checks covers it")
        proc = subprocess.run(
            [sys.executable, "-m", "pinsa.cli", *(a.replace("{FULL}", str(full)) for a in argv)],
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": str(SRC)},
            check=False,
            timeout=120,
        )
        assert proc.returncode == 2, proc.stderr[-2000:]
        assert proc.stderr.startswith("pinsa: error: --out ") and proc.stderr.count("\n") == 1
        assert "not enough free space" in proc.stderr and words in proc.stderr
        assert leftovers(full) == []


# -- verbs that write a log and its picture ------------------------------------------------------


def test_run_writes_its_log_and_picture_together_or_not_at_all(
    tmp_path, monkeypatch, plenty_of_space, need_gl
):
    from pinsa.run import RunJob, run_flattening

    out = tmp_path / "run"
    hit = inject_os_error(monkeypatch, _temp_of("episode.png", out))
    with pytest.raises(InputError, match=r"disk full while writing .*episode.png \(") as info:
        run_flattening(RunJob(seed=1, out_dir=out, max_presses=1))
    assert hit and "nothing was changed" in str(info.value)
    assert not out.exists()  # no episode.json without its episode.png, no empty folder


def test_analyze_writes_its_report_and_figure_together_or_not_at_all(
    tmp_path, tiny_dataset, monkeypatch, plenty_of_space
):
    from pinsa.learning.analysis import AnalyzeJob, run_analyze

    out = tmp_path / "an"
    out.mkdir()
    (out / "press_effect.json").write_text("old")
    inject_os_error(monkeypatch, _temp_of("press_effect.png", out), errno.EDQUOT)
    # --force: the old file is not an analysis, and this test is about the disk, not the kind
    job = AnalyzeJob(tiny_dataset, out, fast_path=False, workers=0, progress=False, force=True)
    with pytest.raises(InputError, match=r"disk quota exceeded while writing .*press_effect\.png"):
        run_analyze(job)
    assert _everything(out) == ["press_effect.json"]
    assert (out / "press_effect.json").read_text() == "old"


def test_the_episode_picture_says_what_each_press_colour_means(monkeypatch):
    """Item 9 of the issue: episode.png colours press points by source; a legend names them."""
    import pinsa.plotting
    from pinsa.config import StationConfig
    from pinsa.dough import Dough
    from pinsa.loop import Episode, PressRecord, ScanRecord
    from pinsa.perception.measure import measure
    from pinsa.run import episode_png
    from pinsa.sim.model import field_cloud

    config = StationConfig()
    dough = Dough.random(config.dough, np.random.default_rng(0), config.hand)
    state = measure(field_cloud(dough, 0.002))
    presses = tuple(
        PressRecord((0.01 * k, 0.0), 0.0, source, "", True, 1.0)
        for k, source in enumerate(("highest", "random", "highest", "my-planner"))
    )
    scans = tuple(
        ScanRecord(k, float(k), state.height_m, state, 0.0, 0.0, 0.0, presses[2 * k : 2 * k + 2])
        for k in range(2)
    )
    episode = Episode("greedy", "max_presses", "budget", scans, None, 10.0)
    figures = []
    monkeypatch.setattr(pinsa.plotting, "figure_png", lambda fig, dpi=110: figures.append(fig))
    episode_png(episode, config)
    legend = figures[0].axes[0].get_legend()
    pinsa.plotting.pyplot().close(figures[0])
    assert legend is not None
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["highest point", "random footprint point", "my-planner"]
