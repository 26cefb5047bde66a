"""``pinsa collect`` never loses presses: no silent overwrite with fewer, no shrinking resume, and a
full disk keeps every committed dough for ``--resume`` and leaves no temporary file."""

from __future__ import annotations

import errno
import shutil
import sys
from pathlib import Path

import pytest

import pinsa.atomic
from pinsa.errors import InputError
from pinsa.learning import collect
from pinsa.learning.collect import CollectJob, parts_dir_for, run_collect
from pinsa.learning.dataset import load_dataset

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "reliability"))
from disk_full import inject_os_error


def _job(path: Path, presses: int, **kw) -> CollectJob:
    return CollectJob(out_path=path, presses=presses, seed=7, backend="model", **kw)


@pytest.fixture(scope="module")
def eighty(tmp_path_factory) -> Path:
    """An 80-press dataset (model backend, ~1 s), copied by each test that changes it."""
    path = tmp_path_factory.mktemp("d80") / "d80.h5"
    run_collect(_job(path, 80))
    return path


@pytest.fixture
def d80(eighty, tmp_path) -> Path:
    path = tmp_path / "D.h5"
    shutil.copyfile(eighty, path)
    return path


def _no_press(*_a, **_k):
    raise AssertionError("a dough was pressed")


def _everything(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_fewer_presses_over_a_dataset_are_refused_before_any_work(d80, monkeypatch):
    before = d80.read_bytes()
    monkeypatch.setitem(collect._PRESS_DOUGH, "model", _no_press)
    with pytest.raises(InputError) as info:
        run_collect(_job(d80, 3))
    message = str(info.value)
    assert "already holds 80 presses; --presses 3 would replace it with fewer" in message
    assert "--resume" in message and "--force" in message and "\n" not in message
    assert d80.read_bytes() == before
    assert _everything(d80.parent) == ["D.h5"]


def test_force_replaces_it(d80, tmp_path):
    res = run_collect(_job(d80, 3, force=True))
    assert res.n_samples == 3 == load_dataset(d80).n_samples
    fresh = load_dataset(run_collect(_job(tmp_path / "fresh.h5", 3)).path)
    assert load_dataset(d80).checksum() == fresh.checksum()


def test_a_file_that_is_no_dataset_is_not_overwritten(tmp_path, monkeypatch):
    path = tmp_path / "notes.h5"
    path.write_bytes(b"my notes, not a dataset\n")
    monkeypatch.setitem(collect._PRESS_DOUGH, "model", _no_press)
    # pinsa.outputs: told by its content, the file is no dataset (not even HDF5)
    not_ours = r"exists and is a file pinsa did not write, not a press dataset .*--force to replace"
    with pytest.raises(InputError, match=not_ours):
        run_collect(_job(path, 3))
    assert path.read_bytes() == b"my notes, not a dataset\n"


def test_resume_with_fewer_presses_keeps_them_all_and_says_so(d80):
    before = d80.read_bytes()
    res = run_collect(_job(d80, 20, resume=True))
    assert res.n_samples == 80 and res.new_doughs == 0
    assert any(
        "already holds 80 presses, more than --presses 20: kept all 80" in n for n in res.notes
    )
    assert "kept all 80" in res.summary()
    assert d80.read_bytes() == before  # untouched, not even rewritten


def test_resume_with_fewer_presses_after_an_interrupted_extension(d80, monkeypatch):
    # an extension to 200 stopped after one more dough: D.h5 (80) and a committed part
    before = load_dataset(d80).checksum()
    real = collect._PRESS_DOUGH["model"]
    pressed: list[int] = []

    def one_then_interrupt(*args, **kwargs):
        if pressed:
            raise KeyboardInterrupt
        pressed.append(1)
        return real(*args, **kwargs)

    monkeypatch.setitem(collect._PRESS_DOUGH, "model", one_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        run_collect(_job(d80, 200, resume=True))
    monkeypatch.undo()
    parts = parts_dir_for(d80)
    assert list(parts.glob("dough_*.h5"))
    res = run_collect(_job(d80, 20, resume=True))
    # the dataset's 80 presses stay, the same as before (the stream is deterministic)
    assert res.n_samples == 80 and "kept all 80" in res.summary()
    assert load_dataset(d80).checksum() == before
    assert not parts.exists()


def test_more_presses_over_a_dataset_are_allowed(d80):
    res = run_collect(_job(d80, 90))
    assert res.n_samples == 90 == load_dataset(d80).n_samples


# -- a full disk during the collection -----------------------------------------------------------


@pytest.fixture
def plenty_of_space(monkeypatch):
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 1 << 40)


def _temp_of(name: str):
    return lambda p: f"/.{name}." in p and p.endswith(".tmp")


def test_disk_full_on_a_later_dough_keeps_the_committed_ones(
    tmp_path, monkeypatch, plenty_of_space
):
    out = tmp_path / "d.h5"
    hit = inject_os_error(monkeypatch, _temp_of("dough_000001.h5"))
    with pytest.raises(InputError) as info:
        run_collect(_job(out, 60))
    message = str(info.value)
    assert hit
    assert message.startswith("disk full while writing ") and "dough_000001.h5" in message
    assert "presses committed before it are kept" in message and "--resume" in message
    parts = parts_dir_for(out)
    assert _everything(tmp_path) == [
        "d.h5.parts",
        "d.h5.parts/dough_000000.h5",
        "d.h5.parts/header.json",
    ]  # no temporary file, no d.h5
    monkeypatch.undo()  # space freed
    res = run_collect(_job(out, 60, resume=True))
    assert res.resumed_samples > 0 and not parts.exists()
    fresh = load_dataset(run_collect(_job(tmp_path / "fresh.h5", 60)).path)
    assert load_dataset(out).checksum() == fresh.checksum()


def test_disk_full_on_the_first_dough_leaves_nothing(tmp_path, monkeypatch, plenty_of_space):
    inject_os_error(monkeypatch, _temp_of("dough_000000.h5"), errno.EDQUOT)
    with pytest.raises(
        InputError, match=r"disk quota exceeded while writing .*dough_000000"
    ) as info:
        run_collect(_job(tmp_path / "d.h5", 10))
    assert "--resume" not in str(info.value)
    assert _everything(tmp_path) == []  # the parts folder it made is gone


def test_disk_full_at_the_final_file_keeps_the_parts_and_the_old_file(
    d80, monkeypatch, plenty_of_space
):
    before = d80.read_bytes()
    inject_os_error(monkeypatch, _temp_of("D.h5"))
    with pytest.raises(InputError) as info:
        run_collect(_job(d80, 100, resume=True))
    message = str(info.value)
    assert message.startswith(f"disk full while writing {d80} ")
    assert "presses are kept in" in message and "--resume" in message
    assert d80.read_bytes() == before
    parts = parts_dir_for(d80)
    assert parts.is_dir() and not [p for p in d80.parent.rglob("*.tmp")]
    monkeypatch.undo()
    assert run_collect(_job(d80, 100, resume=True)).n_samples == 100
    assert not parts.exists()
