"""Recordings of a depth camera (``pinsa record``) and the camera that replays one.

A recording is one ``.npz`` file (numpy's zip of ``.npy`` arrays), written atomically:

==================  ==============  =======================================================
array               dtype, shape    what
==================  ==============  =======================================================
``kind``            str             ``"pinsa recording"``
``format_version``  int             1 (``FORMAT_VERSION``; another version is refused)
``depth_mm``        uint16 (N,H,W)  depth along the optical axis, millimetres, 0 invalid
``image``           uint8 (N,H,W)   the IR image the markers are found in
``timestamps_s``    float64 (N,)    capture times on the recording station's clock
``intrinsics``      float64 (6,)    width height fx fy cx cy, pixels
``distortion``      float64 (K,)    OpenCV's coefficients (Kinect: k1 k2 p1 p2 k3 k4 k5 k6)
``camera``          str             the recorded camera's ``describe()``, as JSON
==================  ==============  =======================================================

``ReplayCamera`` (``[camera] backend = "replay"``) plays the frames in order and starts again
after the last, so the loop and ``pinsa station --check`` run on a still recording as on the
live camera: the same intrinsics and lens, points back-projected through
``pinsa.station.lens``, timestamps from the station clock.

Example:
    >>> import tempfile, pathlib
    >>> import numpy as np
    >>> from pinsa.station.base import SimClock
    >>> from pinsa.types import Frame, Intrinsics
    >>> class Still(Camera):
    ...     def _connect(self): pass
    ...     def _close(self): pass
    ...     def _capture(self, timeout_s):
    ...         k = Intrinsics(4, 3, 2.0, 2.0, 1.5, 1.0)
    ...         depth = np.full((3, 4), 0.8, np.float32)
    ...         return Frame(depth, depth[..., None] * [0, 0, 1], depth.astype(np.uint8), k, 0.0)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "still.npz"
    >>> with Still() as cam:
    ...     info = record_frames(cam, 2, path)
    >>> info.frames, load_recording(path).depth_mm[1, 0, 0]
    (2, np.uint16(800))
    >>> with ReplayCamera(path, SimClock()) as replay:
    ...     [round(float(v), 4) for v in replay.capture().points_m[1, 3]]
    [0.6, 0.0, 0.8]
"""

from __future__ import annotations

import json
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pinsa.atomic import check_output_path, replaced_atomically
from pinsa.backends.depthframe import depth_m_from_mm, depth_mm_from_m, frame_from_depth
from pinsa.config import StationConfig
from pinsa.errors import HardwareError, InputError
from pinsa.station.base import Camera, Clock
from pinsa.types import Frame, Intrinsics

FORMAT_VERSION = 1
KIND = "pinsa recording"
#: OpenCV's distortion vector lengths (``pinsa.station.lens``).
_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)
_MAKE = "make one with `pinsa record --out FILE.npz` (or set [camera] replay_path)"


@dataclass(frozen=True, eq=False)
class Recording:
    """A recording read back and checked (``load_recording``).

    Attributes:
        path: the file.
        depth_mm: (N, H, W) uint16 depth, millimetres, 0 invalid.
        image: (N, H, W) uint8 IR images.
        timestamps_s: (N,) capture times on the recording station's clock.
        intrinsics: the recorded camera's intrinsics and lens distortion.
        source: the recorded camera's ``describe()``.
    """

    path: Path
    depth_mm: NDArray[np.uint16]
    image: NDArray[np.uint8]
    timestamps_s: NDArray[np.float64]
    intrinsics: Intrinsics
    source: dict[str, str]

    @property
    def n_frames(self) -> int:
        """How many frames the recording holds (at least one)."""
        return int(self.depth_mm.shape[0])


@dataclass(frozen=True)
class RecordingInfo:
    """What ``record_frames`` wrote.

    Attributes:
        path: the recording.
        frames: frames in it.
        width, height: image size, pixels.
        duration_s: first to last timestamp.
        source: the recorded camera's ``describe()``.
    """

    path: Path
    frames: int
    width: int
    height: int
    duration_s: float
    source: dict[str, str]


def _intrinsics_array(k: Intrinsics) -> NDArray[np.float64]:
    return np.array([k.width, k.height, k.fx, k.fy, k.cx, k.cy], dtype=np.float64)


def record_frames(
    camera: Camera, n_frames: int, path: str | Path, timeout_s: float = 1.0
) -> RecordingInfo:
    """Capture ``n_frames`` frames from a connected camera and write them as one recording.

    The frames go to ``.npy`` files in a temporary folder beside ``path`` as they arrive (a long
    recording is not held in memory), then into the ``.npz``, which replaces ``path`` atomically:
    a failure part-way leaves ``path`` as it was.

    Args:
        camera: any connected camera (simulated, Kinect, even a replay).
        n_frames: frames to record, >= 1.
        path: the ``.npz`` to write.
        timeout_s: passed to each ``capture``.

    Returns:
        What was written.

    Raises:
        ValueError: ``n_frames`` < 1.
        HardwareError: the camera failed, or its image size or intrinsics changed part-way.
        InputError: ``path`` cannot be written.
    """
    if n_frames < 1:
        raise ValueError(f"record at least one frame, not {n_frames}")
    path = Path(path)
    source = camera.describe()
    first = camera.capture(timeout_s)
    k = first.intrinsics
    shape = (n_frames, k.height, k.width)
    # the frames' memory maps and the .npz coexist until the end: a disk that fills under a
    # memory map kills the process (SIGBUS), so the space is checked now, before any is used
    check_output_path(path, needs_bytes=2 * 3 * n_frames * k.height * k.width)
    with (
        replaced_atomically(path) as tmp,
        tempfile.TemporaryDirectory(
            dir=tmp.parent, prefix=f".{path.name}.", suffix=".frames"
        ) as work,
    ):
        folder = Path(work)
        depth = np.lib.format.open_memmap(folder / "depth_mm.npy", "w+", np.uint16, shape)
        image = np.lib.format.open_memmap(folder / "image.npy", "w+", np.uint8, shape)
        stamps = np.empty(n_frames, dtype=np.float64)
        frame = first
        for i in range(n_frames):
            if i:
                frame = camera.capture(timeout_s)
            if frame.intrinsics != k or np.shape(frame.depth_m) != shape[1:]:
                raise HardwareError(
                    f"recording {path}: frame {i} has other intrinsics or size than frame 0 "
                    f"({np.shape(frame.depth_m)}); nothing was written"
                )
            depth[i] = depth_mm_from_m(frame.depth_m)
            image[i] = np.asarray(frame.image, dtype=np.uint8)
            stamps[i] = frame.timestamp_s
        depth.flush()
        image.flush()
        del depth, image  # the memory maps must be closed before zipping and removing them
        small = {
            "kind": np.array(KIND),
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "timestamps_s": stamps,
            "intrinsics": _intrinsics_array(k),
            "distortion": np.asarray(k.distortion, dtype=np.float64),
            "camera": np.array(json.dumps(source, sort_keys=True)),
        }
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
            for name, array in small.items():
                with zf.open(f"{name}.npy", "w") as member:
                    np.lib.format.write_array(member, array, allow_pickle=False)
            for name in ("depth_mm", "image"):
                zf.write(folder / f"{name}.npy", arcname=f"{name}.npy")
    return RecordingInfo(
        path=path,
        frames=n_frames,
        width=k.width,
        height=k.height,
        duration_s=float(stamps[-1] - stamps[0]),
        source=source,
    )


# -- reading ---------------------------------------------------------------------------------


def _bad(path: Path, what: str) -> InputError:
    return InputError(f"{path}: {what}; record it again with `pinsa record --out {path.name}`")


def _read_all(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise InputError(f"{path}: no such recording; {_MAKE}")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a recording; {_MAKE}")
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(
            f"{path}: not a pinsa recording (not a readable .npz file: {exc}); {_MAKE}"
        ) from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise InputError(f"{path}: a single .npy array, not a pinsa recording (.npz); {_MAKE}")
    with loaded:
        try:
            return {name: loaded[name] for name in loaded.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            # a damaged member, or an object array (allow_pickle=False refuses to run it)
            raise _bad(path, f"damaged or unsafe array in the file ({exc})") from None


def _string(arrays: dict[str, np.ndarray], name: str) -> str | None:
    a = arrays.get(name)
    if a is None or a.shape != () or a.dtype.kind != "U":
        return None
    return str(a[()])


def _need(path: Path, arrays: dict[str, np.ndarray], name: str) -> np.ndarray:
    if name not in arrays:
        raise _bad(path, f"the array {name!r} is missing (has: {', '.join(sorted(arrays))})")
    return arrays[name]


def _intrinsics(path: Path, arrays: dict[str, np.ndarray], h: int, w: int) -> Intrinsics:
    raw = _need(path, arrays, "intrinsics")
    dist = _need(path, arrays, "distortion")
    if raw.shape != (6,) or raw.dtype.kind != "f":
        raise _bad(path, f"'intrinsics' is {raw.dtype} {raw.shape}, expected 6 floats")
    if dist.ndim != 1 or dist.dtype.kind != "f" or dist.size not in _DISTORTION_LENGTHS:
        raise _bad(
            path,
            f"'distortion' is {dist.dtype} {dist.shape}, expected 0, 4, 5, 8, 12 or 14 floats",
        )
    if not (np.isfinite(raw).all() and np.isfinite(dist).all()):
        raise _bad(path, "non-finite intrinsics or distortion")
    width, height, fx, fy, cx, cy = (float(v) for v in raw)
    if (width, height) != (w, h):
        raise _bad(path, f"intrinsics are for {width:g}x{height:g} but the images are {w}x{h}")
    if not (fx > 0 and fy > 0):
        raise _bad(path, f"focal lengths fx {fx:g}, fy {fy:g} must be positive")
    return Intrinsics(w, h, fx, fy, cx, cy, tuple(float(c) for c in dist))


def load_recording(path: str | Path) -> Recording:
    """Read a recording written by ``record_frames`` and check every array.

    Args:
        path: the ``.npz``.

    Returns:
        The recording.

    Raises:
        InputError: one line naming the file and what is wrong: missing, not an ``.npz``, not
            a pinsa recording or another ``format_version``, a missing array, a wrong dtype or
            shape, non-finite intrinsics, no frames.
    """
    path = Path(path)
    arrays = _read_all(path)
    kind = _string(arrays, "kind")
    if kind != KIND:
        raise InputError(
            f"{path}: not a pinsa recording (kind {kind!r}, expected {KIND!r}); {_MAKE}"
        )
    version = arrays.get("format_version")
    if version is None or version.shape != () or version.dtype.kind not in "iu":
        raise _bad(path, "no integer 'format_version'")
    if int(version) != FORMAT_VERSION:
        raise _bad(
            path,
            f"format_version {int(version)}; this pinsa reads version {FORMAT_VERSION} "
            "(update pinsa if a newer one wrote it)",
        )
    depth = _need(path, arrays, "depth_mm")
    image = _need(path, arrays, "image")
    stamps = _need(path, arrays, "timestamps_s")
    if depth.dtype != np.uint16 or depth.ndim != 3:
        raise _bad(path, f"'depth_mm' is {depth.dtype} {depth.shape}, expected uint16 (N, H, W)")
    n, h, w = depth.shape
    if n == 0:
        raise _bad(path, "the recording has no frames")
    if h == 0 or w == 0:
        raise _bad(path, f"the images are empty ({h}x{w})")
    if image.dtype != np.uint8 or image.shape != depth.shape:
        raise _bad(path, f"'image' is {image.dtype} {image.shape}, expected uint8 {depth.shape}")
    if stamps.dtype.kind != "f" or stamps.shape != (n,) or not np.isfinite(stamps).all():
        raise _bad(
            path, f"'timestamps_s' is {stamps.dtype} {stamps.shape}, expected {n} finite floats"
        )
    intrinsics = _intrinsics(path, arrays, h, w)
    camera = _string(arrays, "camera")
    try:
        source = json.loads(camera) if camera is not None else None
    except json.JSONDecodeError:
        source = None
    if not isinstance(source, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in source.items()
    ):
        raise _bad(path, "'camera' is not the recorded camera's description (JSON of strings)")
    return Recording(
        path=path,
        depth_mm=depth,
        image=image,
        timestamps_s=stamps.astype(np.float64),
        intrinsics=intrinsics,
        source=source,
    )


# -- replay ----------------------------------------------------------------------------------


class ReplayCamera(Camera):
    """A camera that plays a recording, frame after frame, and loops to the first after the last.

    The file is read (and checked) when the camera connects.

    Args:
        path: the recording (``record_frames``, ``pinsa record``).
        clock: the station clock; each frame is stamped with its time now.
    """

    def __init__(self, path: str | Path, clock: Clock) -> None:
        super().__init__()
        self.path = Path(path)
        self.clock = clock
        self.recording: Recording | None = None
        self.next_index = 0

    def describe(self) -> dict[str, str]:
        """The file, its frames and lens, and the camera it was recorded from."""
        out = {"camera": "replay of a recording (pinsa record)", "file": str(self.path)}
        rec = self.recording
        if rec is None:
            return {**out, "frames": "not connected (read when the camera connects)"}
        k = rec.intrinsics
        span = float(rec.timestamps_s[-1] - rec.timestamps_s[0])
        out["frames"] = f"{rec.n_frames} frames of {k.width}x{k.height} over {span:.1f} s, looped"
        out["intrinsics"] = f"fx {k.fx:.3f} fy {k.fy:.3f} cx {k.cx:.3f} cy {k.cy:.3f}"
        out["distortion"] = " ".join(f"{c:.6g}" for c in k.distortion) or "none"
        out["source"] = "; ".join(f"{key} {value}" for key, value in rec.source.items())
        return out

    def _connect(self) -> None:
        self.recording = load_recording(self.path)
        self.next_index = 0

    def _close(self) -> None:
        self.recording = None

    def _capture(self, timeout_s: float) -> Frame:
        rec = self.recording
        if rec is None:  # pragma: no cover - capture() refuses before connect()
            raise HardwareError(f"ReplayCamera {self.path}: not connected")
        i = self.next_index
        self.next_index = (i + 1) % rec.n_frames
        return frame_from_depth(
            depth_m_from_mm(rec.depth_mm[i]),
            np.array(rec.image[i]),
            rec.intrinsics,
            self.clock.now_s(),
        )


def open_replay(config: StationConfig, clock: Clock) -> ReplayCamera:
    """The camera replaying ``[camera] replay_path``, not connected.

    A relative ``replay_path`` in a station file was resolved against the file's folder when
    it was loaded (``pinsa.config.PATH_KEYS``); one set in code is taken as given.

    Raises:
        InputError: ``replay_path`` is empty.
    """
    path = config.camera.replay_path
    if not path:
        raise InputError(f'[camera] backend "replay" needs replay_path; {_MAKE}')
    return ReplayCamera(path, clock)
