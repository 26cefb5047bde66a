"""rerun recordings (``pinsa run --rerun``, ``pinsa bench --rerun``): written, then read back."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pinsa.cli import main
from pinsa.config import StationConfig, TaskConfig
from pinsa.errors import InputError

SHORT = StationConfig(task=TaskConfig(max_presses=2))

#: What every scan logs (``pinsa.viz``); entity paths come back with a leading slash.
PER_SCAN = (
    "/board/camera_cloud",
    "/board/dough",
    "/height_map",
    "/board/plan",
    "/board/plan/hand",
    "/metrics/height_mm",
    "/metrics/threshold_mm",
    "/metrics/time_s",
    "/metrics/presses",
)
STATIC = ("/board", "/board/workspace", "/board/roi")


def _trace(ep):
    return (
        [
            (
                s.height_m,
                s.time_s,
                s.state.n_points,
                [(p.xy_m, p.yaw_rad, p.duration_s) for p in s.presses],
            )
            for s in ep.scans
        ],
        ep.duration_s,
        ep.outcome,
    )


def _column(path, entity, column):
    """Every row's value of ``column`` (e.g. ``Scalars:scalars``) logged at ``entity``."""
    from rerun.chunk import RrdReader

    rows = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            if column in batch.schema.names:
                scans = batch.column("scan").to_pylist()
                rows += zip(scans, batch.column(column).to_pylist(), strict=True)
    return [v for _, v in sorted(rows, key=lambda r: r[0])]


@pytest.mark.slow
def test_an_episode_recording_reads_back_scan_by_scan(tmp_path, need_gl):
    pytest.importorskip("rerun")
    from pinsa.run import simulate_episode
    from pinsa.viz import RerunRecorder, read_recording

    path = tmp_path / "rec" / "episode.rrd"
    with RerunRecorder(SHORT, path=path, name="test") as recorder:
        sim = simulate_episode(SHORT, "greedy", 5, recorder=recorder)
    ep = sim.episode
    # the recorder only watches: the episode is the one run without it, bit for bit
    assert _trace(ep) == _trace(simulate_episode(SHORT, "greedy", 5).episode)
    assert ep.n_scans == 3 and ep.presses == 2

    found = read_recording(path)
    for entity in STATIC:
        assert found[entity] == [], entity
    for entity in PER_SCAN:
        assert sorted(set(found[entity])) == list(range(ep.n_scans)), entity
    assert found["/metrics/height_mm"] == list(range(ep.n_scans))  # one H per scan
    # a press each from scans 0 and 1 (presses and TCP paths are cleared at every scan)
    assert found["/board/presses"] == [0, 0, 1, 1, 2]
    assert found["/board/tcp_path"] == [0, 0, 1, 1, 2]

    heights = _column(path, "/metrics/height_mm", "Scalars:scalars")
    assert np.allclose(np.ravel(heights), [s.height_m * 1000 for s in ep.scans])
    times = _column(path, "/metrics/time_s", "Scalars:scalars")
    assert np.allclose(np.ravel(times), [s.time_s for s in ep.scans])
    # the plan of scan 0 is the press made from it; the last scan (budget spent) plans none
    plans = _column(path, "/board/plan", "Points3D:positions")
    assert len(plans) == 2 and len(plans[0]) == 1
    assert np.allclose(plans[0][0][:2], ep.scans[0].presses[0].xy_m)
    # the simulated arm's TCP path: reach, press, clear, going down to the board at the press
    strips = [s for s in _column(path, "/board/tcp_path", "LineStrips3D:strips") if s]
    assert len(strips) == 2 and len(strips[0]) == 3
    press = np.array(strips[0][1])
    assert abs(press[:, 2].min()) < 1e-3 and press[:, 2].max() > 0.05
    assert np.allclose(press[-1, :2], ep.scans[0].presses[0].xy_m, atol=1e-3)
    # the segmented dough (board frame) has as many points as the state measured from
    dough = _column(path, "/board/dough", "Points3D:positions")
    assert [len(d) for d in dough] == [s.state.n_points for s in ep.scans]
    depth = _column(path, "/height_map", "DepthImage:buffer")
    assert len(depth) == ep.n_scans


@pytest.mark.slow
def test_run_and_bench_write_recordings(tmp_path, need_gl):
    pytest.importorskip("rerun")
    from pinsa.bench.table1 import BenchJob, run_bench
    from pinsa.viz import read_recording

    station = tmp_path / "short.toml"
    station.write_text("[task]\nmax_presses = 1\n")
    rrd = tmp_path / "run.rrd"
    argv = ["run", "--station", str(station), "--out", str(tmp_path / "out"), "--quiet"]
    assert main([*argv, "--rerun", str(rrd)]) == 0
    assert sorted(set(read_recording(rrd)["/board/dough"])) == [0, 1]

    res = run_bench(
        BenchJob(
            strategies=("greedy", "human-like"),
            seeds=1,
            workers=1,
            out_dir=tmp_path / "bench",
            station_path=station,
            rerun_dir=tmp_path / "rrd",
        )
    )
    assert sorted(p.name for p in (tmp_path / "rrd").iterdir()) == [
        "greedy_seed0.rrd",
        "human-like_seed0.rrd",
    ]
    for row in res.rows:
        found = read_recording(tmp_path / "rrd" / f"{row.strategy}_seed{row.seed}.rrd")
        assert found["/metrics/height_mm"] == list(range(row.scans))


def test_without_the_sdk_the_flag_is_one_line(tmp_path, monkeypatch, capsys):
    from pinsa.viz import RerunRecorder

    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun now fails
    with pytest.raises(InputError, match=r"pinsa\[viz\]"):
        RerunRecorder(StationConfig(), path=tmp_path / "x.rrd")
    code = main(["run", "--out", str(tmp_path / "out"), "--rerun", str(tmp_path / "x.rrd")])
    assert code == 2
    assert "pip install 'pinsa[viz]'" in capsys.readouterr().err
    assert not (tmp_path / "x.rrd").exists()


def test_a_recorder_needs_a_file_or_a_viewer():
    from pinsa.viz import RerunRecorder

    with pytest.raises(InputError, match="--rerun-serve"):
        RerunRecorder(StationConfig())


_SERVE = """
import urllib.request
from pinsa.config import StationConfig
from pinsa.viz import RerunRecorder

with RerunRecorder(StationConfig(), serve=True, web_port=0, grpc_port=0) as r:
    assert r.web_url.startswith("http://localhost:") and "rerun%2Bhttp" in r.web_url
    with urllib.request.urlopen(r.web_url.split("?")[0], timeout=20) as page:
        assert page.status == 200 and b"<html" in page.read().lower()
    print(r.grpc_url)
"""


def test_serve_hosts_a_web_viewer():
    pytest.importorskip("rerun")
    # in a child: the web viewer's server lives as long as its process
    done = subprocess.run(
        [sys.executable, "-c", _SERVE], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("rerun+http://localhost:")


_NO_IMPORT = """
import sys
import pinsa
from pinsa.cli import main

station, out = sys.argv[1:]
assert main(["run", "--station", station, "--out", out + "/run", "--quiet"]) == 0
argv = ["bench", "--strategies", "greedy", "--seeds", "1", "--workers", "1", "--quiet"]
assert main([*argv, "--station", station, "--out", out + "/bench"]) == 0
print(sorted({m.split(".")[0] for m in sys.modules} & {"rerun", "rerun_bindings", "ray"}))
"""


@pytest.mark.slow
def test_verbs_without_the_flags_never_import_rerun_or_ray(tmp_path, need_gl):
    station = tmp_path / "short.toml"
    station.write_text("[task]\nmax_presses = 1\n")
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(_NO_IMPORT), str(station), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "[]"
