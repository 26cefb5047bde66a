"""Round trip, truncation and error messages of the press-effect dataset format."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from pinsa.errors import InputError
from pinsa.learning.dataset import (
    FORMAT_VERSION,
    DatasetMeta,
    DoughRecord,
    PressDataset,
    concat_records,
    load_dataset,
    write_dataset,
)
from pinsa.types import DoughCloud, Plane

META = DatasetMeta(seed=3, presses_requested=10, station_json="{}", collection_json="{}")


def _record(rng: np.random.Generator, dough_id: int, n_presses: int) -> DoughRecord:
    clouds = tuple(
        DoughCloud(
            points_m=rng.normal(size=(int(rng.integers(5, 40)), 3)),
            plane=Plane((0.0, 0.01, 0.99995), float(rng.normal() * 1e-3)),
            n_roi_points=int(rng.integers(100, 200)),
        )
        for _ in range(n_presses + 1)
    )
    return DoughRecord(
        dough_id=dough_id,
        clouds=clouds,
        true_height_m=tuple(float(v) for v in rng.uniform(0.02, 0.06, n_presses + 1)),
        before=tuple(range(n_presses)),
        after=tuple(range(1, n_presses + 1)),
        press_xy_m=tuple((float(a), float(b)) for a, b in rng.uniform(-0.1, 0.1, (n_presses, 2))),
        yaw_rad=tuple(float(v) for v in rng.uniform(-3, 3, n_presses)),
        kind=tuple(("highest", "random")[int(k)] for k in rng.integers(0, 2, n_presses)),
        end_reason="flat",
        T_board_camera=np.eye(4) + dough_id,
    )


@pytest.fixture
def dataset() -> PressDataset:
    rng = np.random.default_rng(0)
    return PressDataset.from_records(
        META, [_record(rng, 0, 4), _record(rng, 1, 0), _record(rng, 2, 3)]
    )


def test_round_trip_keeps_every_field(tmp_path, dataset):
    path = tmp_path / "d.h5"
    write_dataset(path, dataset)
    back = load_dataset(path)
    assert back.meta == META
    assert back.n_samples == 7 and back.n_doughs == 3 and back.n_clouds == 5 + 1 + 4
    for name, arr in dataset.arrays().items():
        np.testing.assert_array_equal(back.arrays()[name], arr, err_msg=name)
    assert back.dough_end_reason == ("flat", "flat", "flat")
    # sample 5 is dough 2's second press: before = its cloud 1, after = its cloud 2
    s = back.sample(5)
    assert s.dough_id == 2
    np.testing.assert_allclose(s.before.points_m, dataset.cloud_points(5 + 1 + 1), rtol=0)
    np.testing.assert_allclose(s.after.points_m, dataset.cloud_points(5 + 1 + 2), rtol=0)
    assert s.before.plane == dataset.cloud(7).plane
    assert sum(back.kind_counts().values()) == 7


def test_records_round_trip(dataset):
    again = PressDataset.from_records(META, dataset.to_records())
    assert again.checksum() == dataset.checksum()


def test_truncated_record_keeps_a_prefix():
    rec = _record(np.random.default_rng(1), 5, 6)
    t = rec.truncated(2)
    assert t.n_samples == 2 and len(t.clouds) == 3 and t.end_reason == "budget"
    assert t.before == (0, 1) and t.after == (1, 2)
    np.testing.assert_array_equal(t.clouds[2].points_m, rec.clouds[2].points_m)
    assert rec.truncated(6) is rec
    assert len(rec.truncated(0).clouds) == 1


def test_concat_later_record_wins():
    rng = np.random.default_rng(2)
    a, b, b2 = _record(rng, 0, 1), _record(rng, 1, 1), _record(rng, 1, 3)
    merged = concat_records([[a, b], [b2]])
    assert [r.dough_id for r in merged] == [0, 1] and merged[1] is b2


def test_checksum_mismatch_is_reported(tmp_path, dataset):
    path = tmp_path / "d.h5"
    write_dataset(path, dataset)
    with h5py.File(path, "r+") as f:
        f["samples/yaw_rad"][0] += 1.0
    with pytest.raises(InputError, match="checksum mismatch"):
        load_dataset(path)


def test_unknown_version_is_one_line(tmp_path, dataset):
    path = tmp_path / "d.h5"
    write_dataset(path, dataset)
    with h5py.File(path, "r+") as f:
        f.attrs["format_version"] = FORMAT_VERSION + 6
    with pytest.raises(InputError, match=r"format_version 7 is not supported") as err:
        load_dataset(path)
    assert "\n" not in str(err.value)


def test_missing_field(tmp_path, dataset):
    path = tmp_path / "d.h5"
    write_dataset(path, dataset)
    with h5py.File(path, "r+") as f:
        del f["samples/kind"]
    with pytest.raises(InputError, match="missing field 'samples/kind'"):
        load_dataset(path)


def test_not_hdf5_truncated_missing_and_foreign(tmp_path, dataset):
    with pytest.raises(InputError, match="dataset not found; collect one with: pinsa collect"):
        load_dataset(tmp_path / "nope.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"this is not hdf5")
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        load_dataset(junk)
    path = tmp_path / "d.h5"
    write_dataset(path, dataset)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(InputError, match=r"corrupt|not a readable"):
        load_dataset(cut)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(InputError, match="no format_version"):
        load_dataset(foreign)


def test_inconsistent_offsets_are_corrupt(tmp_path, dataset):
    path = tmp_path / "d.h5"
    write_dataset(path, dataset)
    with h5py.File(path, "r+") as f:
        f["clouds/offsets"][-1] += 5
    with pytest.raises(InputError, match="offsets do not match"):
        load_dataset(path)


def test_write_is_atomic_old_file_survives_a_failed_write(tmp_path, dataset, monkeypatch):
    path = tmp_path / "d.h5"
    write_dataset(path, dataset)
    before = path.read_bytes()

    def boom(*_a, **_k):
        raise RuntimeError("killed mid-write")

    monkeypatch.setattr(PressDataset, "checksum", boom)
    with pytest.raises(RuntimeError):
        write_dataset(path, dataset)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["d.h5"]
