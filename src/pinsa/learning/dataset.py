"""The press-effect dataset: segmented clouds before and after each press, in versioned HDF5.

Layout (``format_version`` 1; the same text is stored in the file's ``schema`` attribute)::

    /                      attrs: format_version, schema, seed, presses_requested, station_json,
                                  collection_json, pinsa_version, checksum_sha256,
                                  fresh_dough_sha256
    /clouds/points_m       (P, 3) float32  every scan's dough points, board frame, concatenated
    /clouds/offsets        (C+1,) int64    cloud i is points_m[offsets[i]:offsets[i+1]]
    /clouds/dough_id       (C,)   int64
    /clouds/plane          (C, 4) float64  fitted board plane (nx, ny, nz, offset_m)
    /clouds/n_roi_points   (C,)   int64
    /clouds/true_height_m  (C,)   float64  simulator ground truth H (NaN when unknown)
    /samples/cloud_before  (N,)   int64    index into /clouds
    /samples/cloud_after   (N,)   int64
    /samples/press_xy_m    (N, 2) float64  board-frame TCP xy at the bottom of the press
    /samples/yaw_rad       (N,)   float64
    /samples/dough_id      (N,)   int64
    /samples/kind          (N,)   int8     index into KINDS (highest / random)
    /doughs/dough_id       (D,)   int64
    /doughs/end_reason     (D,)   str      why pressing that dough stopped
    /doughs/T_board_camera (D, 4, 4) float64  the calibration the clouds were segmented with
    /doughs/fresh_dough    (D,)   str      JSON: how the dough is known to be a fresh one, by whom,
                                           when ({"how": "simulated"}, {"how": "terminal", "by":
                                           ...}; see ``pinsa.learning.collect.FreshDough``)

A scan is stored once: after a press it is both that sample's ``after`` and the next sample's
``before``, which halves the file. The checksum (SHA-256 over every array and attribute above but
``doughs/fresh_dough``) turns silent corruption into a clear error on load.

``doughs/fresh_dough`` came later, within format_version 1: it is optional and has its own
checksum (``fresh_dough_sha256``), so a file written before it still loads (every dough's entry
then reads "", unknown) and a pinsa from before it still reads a newer file (it ignores the field).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pinsa.atomic import write_bytes_atomic
from pinsa.errors import InputError
from pinsa.types import DoughCloud, Plane

FORMAT_VERSION = 1
KINDS = ("highest", "random")

SCHEMA = {
    "format_version": FORMAT_VERSION,
    "frames": "board frame: origin at the centre of the working area, z up, board surface z = 0",
    "clouds/points_m": "(P, 3) float32, metres: dough points as segmented, all scans concatenated",
    "clouds/offsets": "(C+1,) int64: cloud i = points_m[offsets[i]:offsets[i+1]]",
    "clouds/dough_id": "(C,) int64: the dough the scan shows",
    "clouds/plane": "(C, 4) float64: fitted board plane normal (3) and offset_m",
    "clouds/n_roi_points": "(C,) int64: valid ROI points before plane removal",
    "clouds/true_height_m": "(C,) float64, metres: simulator ground-truth H, NaN if unknown",
    "samples/cloud_before": "(N,) int64: cloud index of the scan before the press",
    "samples/cloud_after": "(N,) int64: cloud index of the scan after the press",
    "samples/press_xy_m": "(N, 2) float64, metres: board-frame press point (TCP at the bottom)",
    "samples/yaw_rad": "(N,) float64, radians: hand yaw about board z",
    "samples/dough_id": "(N,) int64",
    "samples/kind": f"(N,) int8: index into {list(KINDS)}",
    "doughs/dough_id": "(D,) int64",
    "doughs/end_reason": "(D,) utf-8 str: flat, cap, budget, stalled, perception_failed, ...",
    "doughs/T_board_camera": "(D, 4, 4) float64: camera extrinsics from the markers",
    "doughs/fresh_dough": "(D,) utf-8 JSON str: how the dough is known to be fresh (how, by, "
    "answer, at, os_user); optional, '' when unknown",
    "attrs": "seed, presses_requested, station_json (the station config), collection_json "
    "(collection settings), pinsa_version, checksum_sha256, fresh_dough_sha256 (over "
    "doughs/fresh_dough)",
}

_ARRAYS: dict[str, tuple[str, int]] = {  # name -> (dtype, ndim)
    "clouds/points_m": ("float32", 2),
    "clouds/offsets": ("int64", 1),
    "clouds/dough_id": ("int64", 1),
    "clouds/plane": ("float64", 2),
    "clouds/n_roi_points": ("int64", 1),
    "clouds/true_height_m": ("float64", 1),
    "samples/cloud_before": ("int64", 1),
    "samples/cloud_after": ("int64", 1),
    "samples/press_xy_m": ("float64", 2),
    "samples/yaw_rad": ("float64", 1),
    "samples/dough_id": ("int64", 1),
    "samples/kind": ("int8", 1),
    "doughs/dough_id": ("int64", 1),
    "doughs/T_board_camera": ("float64", 3),
}
_ATTRS = ("seed", "presses_requested", "station_json", "collection_json", "pinsa_version")

_images = itertools.count()  # a name for each in-memory HDF5 file (names must differ)

IntArray = NDArray[np.int64]
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class DatasetMeta:
    """What a dataset was collected with.

    Attributes:
        seed: the collection seed (each dough's generator derives from (seed, dough_id)).
        presses_requested: the ``--presses`` the collection was asked for.
        station_json: the station config as JSON (every section, defaults included).
        collection_json: collection settings as JSON (press mix, per-dough cap, backend).
        pinsa_version: the pinsa that wrote the file.
    """

    seed: int
    presses_requested: int
    station_json: str
    collection_json: str
    pinsa_version: str = ""


@dataclass(frozen=True, eq=False)
class DoughRecord:
    """Everything collected on one dough: its scans and the presses between them.

    Cloud indices in ``before``/``after`` are local to this record. ``fresh_dough`` is how the
    dough is known to be a fresh one (JSON, see the module docstring; "" when unknown).
    """

    dough_id: int
    clouds: tuple[DoughCloud, ...]
    true_height_m: tuple[float, ...]
    before: tuple[int, ...]
    after: tuple[int, ...]
    press_xy_m: tuple[tuple[float, float], ...]
    yaw_rad: tuple[float, ...]
    kind: tuple[str, ...]
    end_reason: str
    T_board_camera: F64
    fresh_dough: str = ""

    @property
    def n_samples(self) -> int:
        """Presses recorded on this dough."""
        return len(self.before)

    def truncated(self, n_samples: int, end_reason: str = "budget") -> DoughRecord:
        """The first ``n_samples`` presses and only the clouds they use."""
        if n_samples >= self.n_samples:
            return self
        before, after = self.before[:n_samples], self.after[:n_samples]
        # with no press left, keep the first scan: it still shows the dough as it started
        used = sorted(set(before) | set(after)) if n_samples else list(range(len(self.clouds)))[:1]
        remap = {old: new for new, old in enumerate(used)}
        return DoughRecord(
            dough_id=self.dough_id,
            clouds=tuple(self.clouds[i] for i in used),
            true_height_m=tuple(self.true_height_m[i] for i in used),
            before=tuple(remap[i] for i in before),
            after=tuple(remap[i] for i in after),
            press_xy_m=self.press_xy_m[:n_samples],
            yaw_rad=self.yaw_rad[:n_samples],
            kind=self.kind[:n_samples],
            end_reason=end_reason,
            T_board_camera=self.T_board_camera,
            fresh_dough=self.fresh_dough,
        )


@dataclass(frozen=True, eq=False)
class PressSample:
    """One press: the dough as the camera saw it before and after, and where it was pressed."""

    before: DoughCloud
    after: DoughCloud
    press_xy_m: tuple[float, float]
    yaw_rad: float
    dough_id: int
    kind: str


@dataclass(frozen=True, eq=False)
class PressDataset:
    """A whole dataset in memory, column by column (see the module docstring for the layout)."""

    meta: DatasetMeta
    points_m: NDArray[np.float32]
    cloud_offsets: IntArray
    cloud_dough_id: IntArray
    cloud_plane: F64
    cloud_n_roi_points: IntArray
    cloud_true_height_m: F64
    cloud_before: IntArray
    cloud_after: IntArray
    press_xy_m: F64
    yaw_rad: F64
    dough_id: IntArray
    kind: NDArray[np.int8]
    dough_ids: IntArray
    dough_end_reason: tuple[str, ...]
    T_board_camera: F64
    dough_fresh: tuple[str, ...] = ()

    @property
    def n_samples(self) -> int:
        """Number of presses."""
        return len(self.cloud_before)

    @property
    def n_clouds(self) -> int:
        """Number of stored scans."""
        return len(self.cloud_dough_id)

    @property
    def n_doughs(self) -> int:
        """Number of doughs."""
        return len(self.dough_ids)

    def cloud_points(self, i: int) -> NDArray[np.float32]:
        """The (n, 3) points of cloud ``i`` (a view, float32)."""
        return self.points_m[self.cloud_offsets[i] : self.cloud_offsets[i + 1]]

    def cloud(self, i: int) -> DoughCloud:
        """Cloud ``i`` as the segmentation returned it."""
        p = self.cloud_plane[i]
        return DoughCloud(
            points_m=self.cloud_points(i).astype(np.float64),
            plane=Plane((float(p[0]), float(p[1]), float(p[2])), float(p[3])),
            n_roi_points=int(self.cloud_n_roi_points[i]),
        )

    def sample(self, i: int) -> PressSample:
        """Sample ``i`` with both clouds."""
        return PressSample(
            before=self.cloud(int(self.cloud_before[i])),
            after=self.cloud(int(self.cloud_after[i])),
            press_xy_m=(float(self.press_xy_m[i, 0]), float(self.press_xy_m[i, 1])),
            yaw_rad=float(self.yaw_rad[i]),
            dough_id=int(self.dough_id[i]),
            kind=KINDS[int(self.kind[i])],
        )

    def kind_counts(self) -> dict[str, int]:
        """How many presses of each kind."""
        return {k: int(np.sum(self.kind == i)) for i, k in enumerate(KINDS)}

    @classmethod
    def from_records(cls, meta: DatasetMeta, records: Sequence[DoughRecord]) -> PressDataset:
        """Concatenate dough records (in the given order) into one dataset."""
        pts: list[NDArray[np.float32]] = []
        sizes: list[int] = []
        c_dough: list[int] = []
        planes: list[list[float]] = []
        n_roi: list[int] = []
        true_h: list[float] = []
        before: list[int] = []
        after: list[int] = []
        xy: list[tuple[float, float]] = []
        yaw: list[float] = []
        s_dough: list[int] = []
        kind: list[int] = []
        for rec in records:
            base = len(c_dough)
            for cloud, th in zip(rec.clouds, rec.true_height_m, strict=True):
                p = np.asarray(cloud.points_m, dtype=np.float32).reshape(-1, 3)
                pts.append(p)
                sizes.append(len(p))
                c_dough.append(rec.dough_id)
                planes.append([*cloud.plane.normal, cloud.plane.offset_m])
                n_roi.append(cloud.n_roi_points)
                true_h.append(th)
            before += [base + i for i in rec.before]
            after += [base + i for i in rec.after]
            xy += list(rec.press_xy_m)
            yaw += list(rec.yaw_rad)
            s_dough += [rec.dough_id] * rec.n_samples
            kind += [KINDS.index(k) for k in rec.kind]
        return cls(
            meta=meta,
            points_m=np.concatenate(pts) if pts else np.zeros((0, 3), np.float32),
            cloud_offsets=np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)]).astype(np.int64),
            cloud_dough_id=np.asarray(c_dough, dtype=np.int64),
            cloud_plane=np.asarray(planes, dtype=np.float64).reshape(-1, 4),
            cloud_n_roi_points=np.asarray(n_roi, dtype=np.int64),
            cloud_true_height_m=np.asarray(true_h, dtype=np.float64),
            cloud_before=np.asarray(before, dtype=np.int64),
            cloud_after=np.asarray(after, dtype=np.int64),
            press_xy_m=np.asarray(xy, dtype=np.float64).reshape(-1, 2),
            yaw_rad=np.asarray(yaw, dtype=np.float64),
            dough_id=np.asarray(s_dough, dtype=np.int64),
            kind=np.asarray(kind, dtype=np.int8),
            dough_ids=np.asarray([r.dough_id for r in records], dtype=np.int64),
            dough_end_reason=tuple(r.end_reason for r in records),
            T_board_camera=np.asarray(
                [r.T_board_camera for r in records], dtype=np.float64
            ).reshape(-1, 4, 4),
            dough_fresh=tuple(r.fresh_dough for r in records),
        )

    def to_records(self) -> list[DoughRecord]:
        """Split back into one record per dough (the inverse of ``from_records``)."""
        records = []
        for d, dough in enumerate(self.dough_ids):
            cidx = np.flatnonzero(self.cloud_dough_id == dough)
            sidx = np.flatnonzero(self.dough_id == dough)
            base = int(cidx[0]) if len(cidx) else 0
            records.append(
                DoughRecord(
                    dough_id=int(dough),
                    clouds=tuple(self.cloud(int(i)) for i in cidx),
                    true_height_m=tuple(float(self.cloud_true_height_m[i]) for i in cidx),
                    before=tuple(int(self.cloud_before[i]) - base for i in sidx),
                    after=tuple(int(self.cloud_after[i]) - base for i in sidx),
                    press_xy_m=tuple(
                        (float(self.press_xy_m[i, 0]), float(self.press_xy_m[i, 1])) for i in sidx
                    ),
                    yaw_rad=tuple(float(self.yaw_rad[i]) for i in sidx),
                    kind=tuple(KINDS[int(self.kind[i])] for i in sidx),
                    end_reason=self.dough_end_reason[d],
                    T_board_camera=self.T_board_camera[d],
                    fresh_dough=self.fresh_of(d),
                )
            )
        return records

    def arrays(self) -> dict[str, np.ndarray]:
        """The stored arrays by their HDF5 name."""
        return {
            "clouds/points_m": self.points_m,
            "clouds/offsets": self.cloud_offsets,
            "clouds/dough_id": self.cloud_dough_id,
            "clouds/plane": self.cloud_plane,
            "clouds/n_roi_points": self.cloud_n_roi_points,
            "clouds/true_height_m": self.cloud_true_height_m,
            "samples/cloud_before": self.cloud_before,
            "samples/cloud_after": self.cloud_after,
            "samples/press_xy_m": self.press_xy_m,
            "samples/yaw_rad": self.yaw_rad,
            "samples/dough_id": self.dough_id,
            "samples/kind": self.kind,
            "doughs/dough_id": self.dough_ids,
            "doughs/T_board_camera": self.T_board_camera,
        }

    def fresh_of(self, d: int) -> str:
        """Dough ``d``'s ``doughs/fresh_dough`` entry (JSON; "" when unknown)."""
        return self.dough_fresh[d] if d < len(self.dough_fresh) else ""

    def fresh_checksum(self) -> str:
        """SHA-256 over ``doughs/fresh_dough``: kept apart from ``checksum`` (module docstring)."""
        fresh = [self.fresh_of(d) for d in range(self.n_doughs)]
        return hashlib.sha256(json.dumps(fresh).encode()).hexdigest()

    def checksum(self) -> str:
        """SHA-256 over every array, the end reasons and the metadata (not ``dough_fresh``)."""
        h = hashlib.sha256()
        for name, arr in sorted(self.arrays().items()):
            a = np.ascontiguousarray(arr, dtype=_ARRAYS[name][0])
            h.update(name.encode())
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
        h.update(json.dumps(list(self.dough_end_reason)).encode())
        h.update(json.dumps(dataclasses.asdict(self.meta), sort_keys=True).encode())
        return h.hexdigest()


def write_dataset(path: str | Path, dataset: PressDataset) -> None:
    """Write ``dataset`` to ``path`` atomically: a temp file beside it, fsync, rename.

    A crash at any moment leaves either the old file or the new one, never a torn file. The HDF5
    file is built in memory and written by ``pinsa.atomic``: HDF5 writing into a full disk
    reports it from the close of a dataset, where h5py can only print it, and then crashes the
    process (a segmentation fault) when the file is closed, leaving the temporary file behind.

    Raises:
        InputError: the folder cannot be created or written, or the disk is full (the old file
            is then left as it was and no temporary file remains).
    """
    write_bytes_atomic(path, dataset_image(dataset))


def dataset_image(dataset: PressDataset) -> bytes:
    """The HDF5 file of ``dataset`` as bytes, the same as HDF5 would write to disk."""
    import h5py

    mem_name = f"pinsa-dataset-{os.getpid()}-{next(_images)}.h5"
    with h5py.File(mem_name, "w", driver="core", backing_store=False) as f:
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["schema"] = json.dumps(SCHEMA, indent=1)
        for key in _ATTRS:
            f.attrs[key] = getattr(dataset.meta, key)
        for name, arr in dataset.arrays().items():
            a = np.ascontiguousarray(arr, dtype=_ARRAYS[name][0])
            if name == "clouds/points_m" and len(a):
                # chunked + shuffle/gzip: clouds are most of the file and compress ~2x
                f.create_dataset(
                    name,
                    data=a,
                    chunks=(min(len(a), 32768), 3),
                    compression="gzip",
                    compression_opts=4,
                    shuffle=True,
                )
            else:
                f.create_dataset(name, data=a)
        f.create_dataset(
            "doughs/end_reason",
            data=np.array(dataset.dough_end_reason, dtype=object),
            dtype=h5py.string_dtype(),
        )
        f.create_dataset(
            "doughs/fresh_dough",
            data=np.array([dataset.fresh_of(d) for d in range(dataset.n_doughs)], dtype=object),
            dtype=h5py.string_dtype(),
        )
        f.attrs["checksum_sha256"] = dataset.checksum()
        f.attrs["fresh_dough_sha256"] = dataset.fresh_checksum()
        f.flush()
        return bytes(f.id.get_file_image())


def load_dataset(path: str | Path) -> PressDataset:
    """Read and check a dataset written by ``write_dataset``.

    Raises:
        InputError: missing file, not HDF5, not a pinsa dataset, unknown ``format_version``, a
            missing field, inconsistent shapes, or a checksum mismatch (corruption).
    """
    import h5py

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: dataset not found; collect one with: pinsa collect --out {path}")
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise InputError(
            f"{path}: not a readable HDF5 file (corrupt or truncated); re-collect it, or "
            "'pinsa collect --resume' if the collection was interrupted"
        ) from None
    try:
        with f:
            return _read(f, path)
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: corrupt dataset ({type(exc).__name__}: {exc})") from None


def dataset_size(path: str | Path) -> int:
    """How many presses the dataset at ``path`` holds, read without loading it.

    Raises:
        InputError: no file, or not a readable pinsa dataset.
    """
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if "format_version" not in f.attrs or "samples/cloud_before" not in f:
                raise InputError(f"{path}: not a pinsa dataset")
            return int(f["samples/cloud_before"].shape[0])
    except FileNotFoundError:
        raise InputError(f"{path}: dataset not found") from None
    except OSError:
        raise InputError(
            f"{path}: not a readable HDF5 file (corrupt, truncated or foreign)"
        ) from None


def _read(f: Any, path: Path) -> PressDataset:
    if "format_version" not in f.attrs:
        raise InputError(f"{path}: not a pinsa dataset (no format_version attribute)")
    version = int(f.attrs["format_version"])
    if version != FORMAT_VERSION:
        raise InputError(
            f"{path}: dataset format_version {version} is not supported "
            f"(this pinsa reads version {FORMAT_VERSION}); re-collect it with this pinsa"
        )
    for key in (*_ATTRS, "checksum_sha256"):
        if key not in f.attrs:
            raise InputError(f"{path}: missing attribute {key!r} (corrupt or foreign file)")
    arrays: dict[str, np.ndarray] = {}
    for name, (dtype, ndim) in _ARRAYS.items():
        if name not in f:
            raise InputError(f"{path}: missing field {name!r} (corrupt or foreign file)")
        a = np.asarray(f[name][()])
        if a.ndim != ndim:
            raise InputError(f"{path}: field {name!r} has {a.ndim} dimensions, expected {ndim}")
        arrays[name] = a.astype(dtype, copy=False)
    if "doughs/end_reason" not in f:
        raise InputError(f"{path}: missing field 'doughs/end_reason' (corrupt or foreign file)")
    reasons = _strings(f["doughs/end_reason"][()])
    # optional (module docstring): a file from before it has none, every dough's entry is ""
    fresh = _strings(f["doughs/fresh_dough"][()]) if "doughs/fresh_dough" in f else ()
    meta = DatasetMeta(
        seed=int(f.attrs["seed"]),
        presses_requested=int(f.attrs["presses_requested"]),
        station_json=str(f.attrs["station_json"]),
        collection_json=str(f.attrs["collection_json"]),
        pinsa_version=str(f.attrs["pinsa_version"]),
    )
    ds = PressDataset(
        meta=meta,
        points_m=arrays["clouds/points_m"],
        cloud_offsets=arrays["clouds/offsets"],
        cloud_dough_id=arrays["clouds/dough_id"],
        cloud_plane=arrays["clouds/plane"],
        cloud_n_roi_points=arrays["clouds/n_roi_points"],
        cloud_true_height_m=arrays["clouds/true_height_m"],
        cloud_before=arrays["samples/cloud_before"],
        cloud_after=arrays["samples/cloud_after"],
        press_xy_m=arrays["samples/press_xy_m"],
        yaw_rad=arrays["samples/yaw_rad"],
        dough_id=arrays["samples/dough_id"],
        kind=arrays["samples/kind"],
        dough_ids=arrays["doughs/dough_id"],
        dough_end_reason=reasons,
        T_board_camera=arrays["doughs/T_board_camera"],
        dough_fresh=fresh,
    )
    _check_consistent(ds, path)
    if ds.checksum() != str(f.attrs["checksum_sha256"]):
        raise InputError(
            f"{path}: corrupt dataset (checksum mismatch); re-collect it, or "
            "'pinsa collect --resume' if it came from an interrupted collection"
        )
    if "doughs/fresh_dough" in f and ds.fresh_checksum() != str(
        f.attrs.get("fresh_dough_sha256", "")
    ):
        raise InputError(
            f"{path}: corrupt dataset (doughs/fresh_dough checksum mismatch); re-collect it, or "
            "'pinsa collect --resume' if it came from an interrupted collection"
        )
    return ds


def _strings(values: Any) -> tuple[str, ...]:
    return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in values)


def _check_consistent(ds: PressDataset, path: Path) -> None:
    c, n, d = ds.n_clouds, ds.n_samples, ds.n_doughs
    problems = []
    if ds.points_m.shape[1:] != (3,):
        problems.append("clouds/points_m must be (P, 3)")
    if len(ds.cloud_offsets) != c + 1 or (c and ds.cloud_offsets[-1] != len(ds.points_m)):
        problems.append("clouds/offsets do not match clouds/points_m")
    if np.any(np.diff(ds.cloud_offsets) < 0):
        problems.append("clouds/offsets decrease")
    if ds.cloud_plane.shape != (c, 4):
        problems.append(f"clouds/plane must be ({c}, 4)")
    if ds.T_board_camera.shape != (d, 4, 4):
        problems.append(f"doughs/T_board_camera must be ({d}, 4, 4)")
    if len(ds.cloud_n_roi_points) != c or len(ds.cloud_true_height_m) != c:
        problems.append("per-cloud fields differ in length")
    if ds.press_xy_m.shape != (n, 2):
        problems.append(f"samples/press_xy_m must be ({n}, 2)")
    if not (len(ds.cloud_after) == len(ds.yaw_rad) == len(ds.dough_id) == len(ds.kind) == n):
        problems.append("per-sample fields differ in length")
    if len(ds.dough_end_reason) != d:
        problems.append("doughs/end_reason has the wrong length")
    if ds.dough_fresh and len(ds.dough_fresh) != d:
        problems.append("doughs/fresh_dough has the wrong length")
    for name, idx in (("cloud_before", ds.cloud_before), ("cloud_after", ds.cloud_after)):
        if n and (idx.min() < 0 or idx.max() >= c):
            problems.append(f"samples/{name} points outside /clouds")
    if n and (ds.kind.min() < 0 or ds.kind.max() >= len(KINDS)):
        problems.append("samples/kind outside KINDS")
    if problems:
        raise InputError(f"{path}: corrupt dataset ({problems[0]})")


def concat_records(parts: Iterable[Sequence[DoughRecord]]) -> list[DoughRecord]:
    """Merge record lists; a later record for the same dough id replaces an earlier one."""
    by_id: dict[int, DoughRecord] = {}
    for records in parts:
        for rec in records:
            by_id[rec.dough_id] = rec
    return [by_id[k] for k in sorted(by_id)]
