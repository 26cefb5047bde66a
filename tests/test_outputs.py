"""No verb replaces a file it did not write, or its own input, without ``--force`` (issue 22, 2.1).

One rule (``pinsa.outputs``): an output may replace only a file of its own kind, never an input
of the same command, and a benchmark journal only with ``--resume`` or ``--force``; a replaced
benchmark leaves no stale figures. Each case of the issue is here, run through the CLI as a user
runs it, and each checks that the file refused is byte for byte what it was.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pinsa.cli import main
from pinsa.config import load_station
from pinsa.outputs import (
    DATASET,
    DOUGH_MODEL,
    EPISODE,
    JOURNAL,
    PNG,
    RECORDING,
    STATION,
    check_replace,
    kind_of,
)


def _refused(capsys, argv: list[str], *needles: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pinsa: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """A small press dataset on the dough model (no camera), as ``pinsa collect`` writes."""
    from pinsa.learning.collect import CollectJob, run_collect

    path = tmp_path_factory.mktemp("data") / "d.h5"
    run_collect(CollectJob(out_path=path, presses=12, seed=0, backend="model"))
    return path


def _station_file(path: Path, text: str = "[task]\nmax_presses = 2\n") -> Path:
    path.write_text(text)
    return path


def test_kinds_are_told_by_content_not_by_name(tmp_path, dataset):
    assert kind_of(dataset) is DATASET
    station = _station_file(tmp_path / "model.toml")
    assert kind_of(station) is STATION and not DOUGH_MODEL.holds(station)
    (tmp_path / "notes.txt").write_text("my notes")
    assert kind_of(tmp_path / "notes.txt") is None
    check_replace(tmp_path / "absent.h5", DATASET)  # nothing there: nothing to refuse
    (tmp_path / "empty.h5").write_bytes(b"")
    check_replace(tmp_path / "empty.h5", DATASET)  # an empty file holds nothing to lose


def test_fit_never_writes_over_the_dataset_it_fits(tmp_path, dataset, capsys):
    before = dataset.read_bytes()
    for force in ([], ["--force"]):
        argv = ["fit", str(dataset), "--kind", "learned", "--out", str(dataset), *force]
        _refused(capsys, argv, "is also this command's input", str(dataset))
    assert dataset.read_bytes() == before


def test_fit_does_not_replace_a_station_file(tmp_path, dataset, capsys):
    station = _station_file(tmp_path / "station.toml")
    before = station.read_bytes()
    argv = ["fit", str(dataset), "--out", str(station), "--quiet"]
    _refused(capsys, argv, "exists and is a station file, not a dough model file", "--force")
    assert station.read_bytes() == before


def test_station_out_does_not_replace_a_dataset_unless_forced(tmp_path, dataset, capsys):
    copy = tmp_path / "data.h5"
    copy.write_bytes(dataset.read_bytes())
    before = copy.read_bytes()
    _refused(
        capsys,
        ["station", "--out", str(copy)],
        "exists and is a press dataset (HDF5), not a station file",
    )
    assert copy.read_bytes() == before
    assert main(["station", "--out", str(copy), "--force"]) == 0
    assert kind_of(copy) is STATION
    capsys.readouterr()
    # a station file over a station file is its own kind: no --force needed
    assert main(["station", "--out", str(copy)]) == 0


def test_station_out_never_replaces_the_station_file_it_reads(tmp_path, capsys):
    station = _station_file(tmp_path / "s.toml")
    before = station.read_bytes()
    argv = ["station", "--station", str(station), "--out", str(station), "--force"]
    _refused(capsys, argv, "is also this command's input (--station")
    assert station.read_bytes() == before


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "rec.npz"
    assert main(["record", "--out", str(path), "--frames", "2"]) == 0
    return path


@pytest.mark.usefixtures("need_gl")
def test_record_never_replaces_the_recording_the_replay_camera_reads(tmp_path, recording, capsys):
    capsys.readouterr()
    station = _station_file(
        tmp_path / "replay.toml", f'[camera]\nbackend = "replay"\nreplay_path = "{recording}"\n'
    )
    before = recording.read_bytes()
    for force in ([], ["--force"]):
        argv = ["record", "--station", str(station), "--out", str(recording), *force]
        _refused(capsys, argv, "is also this command's input ([camera] replay_path")
    assert recording.read_bytes() == before
    # another recording may be replaced by a recording: it is of its own kind
    other = tmp_path / "other.npz"
    other.write_bytes(before)
    assert main(["record", "--out", str(other), "--frames", "1"]) == 0
    assert kind_of(other) is RECORDING and other.read_bytes() != before


@pytest.mark.usefixtures("need_gl")
def test_record_and_capture_do_not_replace_another_kind(tmp_path, dataset, capsys):
    target = tmp_path / "d.npz"
    target.write_bytes(dataset.read_bytes())
    _refused(capsys, ["record", "--out", str(target)], "a press dataset (HDF5), not a pinsa record")
    cloud = tmp_path / "cloud.npy"
    cloud.write_bytes(dataset.read_bytes())
    _refused(capsys, ["capture", "--out", str(cloud)], "not a NumPy array")
    calib = tmp_path / "calib.json"
    calib.write_text('{"my": "notes"}')
    _refused(capsys, ["calibrate", "--out", str(calib)], "a file pinsa did not write")
    assert calib.read_text() == '{"my": "notes"}'


@pytest.mark.usefixtures("need_gl")
def test_run_replaces_its_own_episode_but_not_other_files(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", "--out", str(out), "--max-presses", "1", "--quiet"]
    assert main(argv) == 0 and main(argv) == 0  # the second run replaces the first's files
    assert kind_of(out / "episode.json") is EPISODE and kind_of(out / "episode.png") is PNG
    capsys.readouterr()
    (out / "episode.json").write_text("my own notes")
    _refused(capsys, argv, "episode.json: exists and is a file pinsa did not write")
    assert (out / "episode.json").read_text() == "my own notes"


def _bench(out: Path, station: Path, strategies: str, *extra: str) -> list[str]:
    return [
        "bench",
        "--strategies",
        strategies,
        "--seeds",
        "1",
        "--workers",
        "1",
        "--out",
        str(out),
        "--station",
        str(station),
        "--quiet",
        *extra,
    ]


@pytest.mark.slow
@pytest.mark.usefixtures("need_gl")
def test_bench_keeps_its_journal_and_a_forced_one_leaves_no_stale_figures(tmp_path, capsys):
    station = _station_file(tmp_path / "s.toml")
    out = tmp_path / "bench"
    assert main(_bench(out, station, "greedy,human-like")) == 0
    journal = out / "episodes.jsonl"
    before = journal.read_bytes()
    assert JOURNAL.holds(journal) and (out / "fig7_human-like.png").exists()
    capsys.readouterr()
    _refused(
        capsys,
        _bench(out, station, "greedy"),
        "holds an earlier benchmark (episodes.jsonl, 2 episodes)",
        "--resume continues it, --force replaces it",
    )
    assert journal.read_bytes() == before
    assert main(_bench(out, station, "greedy", "--force")) == 0
    assert len(journal.read_text().splitlines()) == 2  # the header and the one new episode
    assert sorted(p.name for p in out.glob("fig*.png")) == ["fig6_greedy.png", "fig7_greedy.png"]
    assert "human-like" not in (out / "table1.md").read_text()


def test_relative_paths_in_a_station_file_are_the_files_folder(tmp_path, monkeypatch, capsys):
    folder = tmp_path / "lab"
    folder.mkdir()
    station = _station_file(
        folder / "station.toml",
        '[camera]\nbackend = "replay"\nreplay_path = "rec.npz"\n'
        '[task]\ncalibration_file = "calib/last.json"\n'
        '[model]\ndough_model = "../models/dough_model.toml"\n',
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    config = load_station("../lab/station.toml")
    assert config.camera.replay_path == str(folder / "rec.npz")
    assert config.task.calibration_file == str(folder / "calib" / "last.json")
    assert config.model.dough_model == str(tmp_path / "models" / "dough_model.toml")
    # absolute paths stay as they are, and a message names the resolved file
    assert load_station(station).camera.replay_path == str(folder / "rec.npz")
    assert main(["capture", "--station", str(station), "--out", "c.npy"]) != 0
    err = capsys.readouterr().err
    assert str(folder / "rec.npz") in err, err


def test_outputs_refuse_before_any_work(tmp_path, dataset, capsys, monkeypatch):
    # the dataset is never even read: the refusal comes first
    monkeypatch.setattr("pinsa.learning.fit_job.load_dataset", pytest.fail)
    station = _station_file(tmp_path / "s.toml")
    _refused(capsys, ["fit", str(dataset), "--out", str(station)], "not a dough model file")
    np.testing.assert_equal(station.read_text(), "[task]\nmax_presses = 2\n")
