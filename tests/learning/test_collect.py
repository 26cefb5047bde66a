"""Collection: determinism, the stream-prefix property, and resume after a real SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from pinsa.errors import InputError
from pinsa.learning.collect import CollectJob, parts_dir_for, run_collect
from pinsa.learning.dataset import load_dataset


def _job(path: Path, presses: int, seed: int = 3, **kw) -> CollectJob:
    # the model backend: the same collection logic without the renderer, ~100 presses/s
    kw.setdefault("backend", "model")
    return CollectJob(out_path=path, presses=presses, seed=seed, **kw)


def test_collects_exactly_n_presses_with_consecutive_scans(tmp_path):
    res = run_collect(_job(tmp_path / "d.h5", 50))
    ds = load_dataset(tmp_path / "d.h5")
    assert res.n_samples == ds.n_samples == 50
    assert not parts_dir_for(tmp_path / "d.h5").exists()
    assert set(ds.kind_counts()) == {"highest", "random"} and ds.kind_counts()["random"] > 0
    # a scan after a press is the next press's scan before, on the same dough
    same = ds.dough_id[1:] == ds.dough_id[:-1]
    np.testing.assert_array_equal(ds.cloud_after[:-1][same], ds.cloud_before[1:][same])
    assert np.all(ds.cloud_dough_id[ds.cloud_before] == ds.dough_id)
    assert np.all(ds.cloud_after == ds.cloud_before + 1)
    # the last dough is cut by the budget, the others ended on their own
    assert ds.dough_end_reason[-1] == "budget"
    assert set(ds.dough_end_reason[:-1]) <= {"flat", "cap", "stalled"}
    # a press at the highest point presses where the before scan is highest
    from pinsa.perception.measure import measure

    i = int(np.flatnonzero(ds.kind == 0)[0])
    s = ds.sample(i)
    assert s.press_xy_m == pytest.approx(measure(s.before).highest_xy_m)
    assert "collect" in res.summary() and "50 presses" in res.summary()


def test_same_seed_same_dataset_other_seed_differs(tmp_path):
    a = load_dataset(run_collect(_job(tmp_path / "a.h5", 30)).path)
    b = load_dataset(run_collect(_job(tmp_path / "b.h5", 30)).path)
    c = load_dataset(run_collect(_job(tmp_path / "c.h5", 30, seed=4)).path)
    assert a.checksum() == b.checksum()
    assert a.checksum() != c.checksum()


def test_extend_gives_the_prefix_of_the_stream_and_only_force_shrinks(tmp_path):
    full = load_dataset(run_collect(_job(tmp_path / "full.h5", 70)).path)
    first = int(np.sum(full.dough_id == full.dough_ids[0]))
    path = tmp_path / "grow.h5"
    run_collect(_job(path, first + 3))  # the first dough whole, the second cut by the budget
    res = run_collect(_job(path, 70, resume=True))
    # the whole dough is kept; the cut one is pressed again in full, identically
    assert res.resumed_samples == first
    assert load_dataset(path).checksum() == full.checksum()
    # --resume never shrinks a finished collection; --force replaces it with the shorter one
    res = run_collect(_job(path, 40, resume=True))
    assert res.n_samples == 70 and load_dataset(path).checksum() == full.checksum()
    small = load_dataset(run_collect(_job(tmp_path / "small.h5", 40)).path)
    run_collect(_job(path, 40, force=True))
    assert load_dataset(path).checksum() == small.checksum()


def test_parts_without_resume_and_other_settings_are_refused(tmp_path):
    path = tmp_path / "d.h5"
    parts_dir_for(path).mkdir()
    with pytest.raises(InputError, match="interrupted collection is there; continue it with"):
        run_collect(_job(path, 10))
    run_collect(_job(path, 10, resume=True))
    with pytest.raises(InputError, match="different --seed"):
        run_collect(_job(path, 20, seed=9, resume=True))
    with pytest.raises(InputError, match="different collection settings"):
        run_collect(_job(path, 20, resume=True, highest_fraction=0.5))


def test_bad_settings_are_one_line_errors(tmp_path):
    for kw, msg in (
        ({"seed": -1}, "--seed must be >= 0"),
        ({"highest_fraction": 1.5}, "highest_fraction"),
        ({"backend": "gazebo"}, "unknown backend 'gazebo'; known: station, model"),
    ):
        with pytest.raises(InputError, match=msg):
            run_collect(_job(tmp_path / "x.h5", 5, **kw))
    (tmp_path / "dir.h5").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        run_collect(_job(tmp_path / "dir.h5", 5))


_CHILD = textwrap.dedent(
    """
    import sys
    from pinsa.learning.collect import CollectJob, run_collect
    run_collect(CollectJob(out_path=sys.argv[1], presses=int(sys.argv[2]), seed=3,
                           backend="model"))
    """
)


@pytest.mark.slow
def test_resume_after_sigkill_ends_with_the_uninterrupted_samples(tmp_path):
    presses = 160
    reference = load_dataset(run_collect(_job(tmp_path / "ref.h5", presses)).path)
    path = tmp_path / "killed.h5"
    parts = parts_dir_for(path)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2] / "src")}
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path), str(presses)], env=env)
    try:
        deadline = time.monotonic() + 60
        while len(list(parts.glob("dough_*.h5"))) < 2:
            assert child.poll() is None, "the collection ended before it could be killed"
            assert time.monotonic() < deadline, "no dough was committed within 60 s"
            time.sleep(0.01)
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    assert not path.exists()
    committed = sorted(parts.glob("dough_*.h5"))
    n_committed = sum(load_dataset(p).n_samples for p in committed)
    assert 0 < n_committed < presses
    res = run_collect(_job(path, presses, resume=True))
    assert res.resumed_samples == n_committed
    assert res.n_samples == presses
    resumed = load_dataset(path)
    assert resumed.checksum() == reference.checksum()
    for name, arr in reference.arrays().items():
        np.testing.assert_array_equal(resumed.arrays()[name], arr, err_msg=name)
    assert not parts.exists()
