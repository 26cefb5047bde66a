"""Recordings: written from any camera, replayed frame for frame, and every bad file refused."""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pinsa.backends.kinect.camera import KinectCamera
from pinsa.backends.kinect.config import KinectConfig
from pinsa.backends.replay import (
    FORMAT_VERSION,
    ReplayCamera,
    load_recording,
    open_replay,
    record_frames,
)
from pinsa.config import StationConfig
from pinsa.errors import HardwareError, InputError
from pinsa.station.base import Camera, SimClock
from pinsa.types import Frame, Intrinsics

LENS = Intrinsics(8, 6, 5.0, 5.5, 3.6, 2.4, (0.1, -0.01, 0.0, 0.0, 0.0))


@pytest.fixture
def k4a(k4a):
    """The shared fake pyk4a (conftest), with one noisy device plugged in."""
    k4a.DEVICES[:] = [k4a.FakeDevice(noise_m=0.002, seed=5)]
    return k4a


class Tap(Camera):
    """Passes another camera's frames through and keeps them."""

    def __init__(self, inner: Camera) -> None:
        super().__init__()
        self.inner = inner
        self.frames: list[Frame] = []

    def describe(self) -> dict[str, str]:
        return self.inner.describe()

    def _connect(self) -> None:
        self.inner.connect()

    def _close(self) -> None:
        self.inner.close()

    def _capture(self, timeout_s: float) -> Frame:
        frame = self.inner.capture(timeout_s)
        self.frames.append(frame)
        return frame


class Scripted(Camera):
    """Frames with a known depth ramp; ``fail_at`` raises there; ``lens_at`` changes the lens."""

    def __init__(self, fail_at: int | None = None, lens_at: int | None = None) -> None:
        super().__init__()
        self.i = 0
        self.fail_at = fail_at
        self.lens_at = lens_at

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _capture(self, timeout_s: float) -> Frame:
        i, self.i = self.i, self.i + 1
        if i == self.fail_at:
            raise HardwareError("scripted camera: no frame")
        k = replace(LENS, fx=6.0) if i == self.lens_at else LENS
        depth = np.linspace(0.5, 1.2, 48, dtype=np.float32).reshape(6, 8) + 0.01 * i
        depth[0, :2] = 0.0
        image = (np.arange(48, dtype=np.uint8).reshape(6, 8) * 5 + i).astype(np.uint8)
        return Frame(depth, np.zeros((6, 8, 3), np.float32), image, k, 0.1 * i)


# -- round trip ----------------------------------------------------------------------------


def test_a_kinect_recording_replays_frame_for_frame_and_loops(k4a, tmp_path):
    path = tmp_path / "kinect.npz"
    tap = Tap(KinectCamera(KinectConfig(warmup_frames=0), SimClock()))
    with tap:
        info = record_frames(tap, 3, path)
    assert (info.frames, info.width, info.height) == (3, 640, 576)
    assert info.source["device"] == "device_id 0, serial 000123412012"
    assert [p.name for p in tmp_path.iterdir()] == ["kinect.npz"]  # no temporary left

    clock = SimClock()
    with ReplayCamera(path, clock) as replay:
        facts = replay.describe()
        played = []
        for _ in range(4):
            clock.advance(1.0)
            played.append(replay.capture())
    for live, again in zip(tap.frames, played, strict=False):
        assert again.intrinsics == live.intrinsics and again.intrinsics.distorted
        np.testing.assert_array_equal(again.depth_m, live.depth_m)  # whole mm either way
        np.testing.assert_array_equal(again.image, live.image)
        np.testing.assert_allclose(again.points_m, live.points_m, atol=1e-7)
    assert not np.array_equal(played[0].depth_m, played[1].depth_m)  # noisy: each frame its own
    np.testing.assert_array_equal(played[3].depth_m, played[0].depth_m)  # looped to the first
    assert [f.timestamp_s for f in played] == [1.0, 2.0, 3.0, 4.0]  # the replay's clock
    assert facts["file"] == str(path)
    assert facts["frames"].startswith("3 frames of 640x576")
    assert "serial 000123412012" in facts["source"]
    assert facts["distortion"].startswith("0.548 -0.021 0 0")


def test_depth_is_kept_to_the_millimetre_and_timestamps_as_recorded(tmp_path):
    path = tmp_path / "r.npz"
    with Scripted() as cam:
        record_frames(cam, 2, path)
    rec = load_recording(path)
    expected = Scripted()
    expected.connect()
    for i in range(2):
        frame = expected.capture()
        np.testing.assert_array_equal(rec.depth_mm[i], np.rint(frame.depth_m * 1000))
        np.testing.assert_array_equal(rec.image[i], frame.image)
        replayed_m = rec.depth_mm[i] / 1000.0
        assert np.abs(replayed_m - frame.depth_m).max() <= 0.5e-3 + 1e-7
    assert rec.depth_mm.dtype == np.uint16 and rec.depth_mm[0, 0, 0] == 0
    np.testing.assert_allclose(rec.timestamps_s, [0.0, 0.1])
    assert rec.intrinsics == LENS and rec.n_frames == 2
    assert rec.source == {"camera": "Scripted"}


def test_a_failure_part_way_writes_nothing_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "r.npz"
    path.write_bytes(b"old")
    with Scripted(fail_at=2) as cam, pytest.raises(HardwareError, match="no frame"):
        record_frames(cam, 4, path)
    with Scripted(lens_at=1) as cam, pytest.raises(HardwareError, match="frame 1 has other"):
        record_frames(cam, 3, path)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"]
    with Scripted() as cam, pytest.raises(ValueError, match="at least one frame"):
        record_frames(cam, 0, path)


def test_open_replay_reads_the_station_files_path_as_given(tmp_path, monkeypatch):
    with Scripted() as cam:
        record_frames(cam, 1, tmp_path / "rec.npz")
    monkeypatch.chdir(tmp_path)
    base = StationConfig()
    config = replace(base, camera=replace(base.camera, backend="replay", replay_path="rec.npz"))
    from pinsa.backends.factory import open_camera

    cam = open_camera(config, np.random.default_rng(0))
    assert isinstance(cam, ReplayCamera) and cam.path == Path("rec.npz")
    with cam:
        assert cam.capture().intrinsics == LENS
    assert "not connected" in cam.describe()["frames"]
    with pytest.raises(InputError, match="needs replay_path"):
        open_replay(replace(base, camera=replace(base.camera, replay_path="")), SimClock())


# -- bad files -----------------------------------------------------------------------------


def _arrays() -> dict[str, np.ndarray]:
    n, h, w = 2, 6, 8
    return {
        "kind": np.array("pinsa recording"),
        "format_version": np.array(FORMAT_VERSION),
        "depth_mm": np.full((n, h, w), 800, np.uint16),
        "image": np.zeros((n, h, w), np.uint8),
        "timestamps_s": np.array([0.0, 0.033]),
        "intrinsics": np.array([w, h, 5.0, 5.0, 3.5, 2.5]),
        "distortion": np.array([0.1, -0.01, 0.0, 0.0, 0.0]),
        "camera": np.array(json.dumps({"camera": "test"})),
    }


def _with(**changes) -> dict[str, np.ndarray]:
    arrays = _arrays()
    for name, value in changes.items():
        if value is None:
            del arrays[name]
        else:
            arrays[name] = value
    return arrays


BAD = {
    "wrong kind": (_with(kind=np.array("pinsa dataset")), "not a pinsa recording"),
    "no kind": (_with(kind=None), "not a pinsa recording"),
    "newer version": (
        _with(format_version=np.array(2)),
        "format_version 2; this pinsa reads version 1",
    ),
    "no version": (_with(format_version=None), "no integer 'format_version'"),
    "no depth": (_with(depth_mm=None), "'depth_mm' is missing"),
    "no image": (_with(image=None), "'image' is missing"),
    "no timestamps": (_with(timestamps_s=None), "'timestamps_s' is missing"),
    "no intrinsics": (_with(intrinsics=None), "'intrinsics' is missing"),
    "no distortion": (_with(distortion=None), "'distortion' is missing"),
    "float depth": (_with(depth_mm=np.full((2, 6, 8), 0.8)), "'depth_mm' is float64"),
    "2-d depth": (_with(depth_mm=np.zeros((6, 8), np.uint16)), r"expected uint16 \(N, H, W\)"),
    "no frames": (
        _with(
            depth_mm=np.zeros((0, 6, 8), np.uint16),
            image=np.zeros((0, 6, 8), np.uint8),
            timestamps_s=np.zeros(0),
        ),
        "has no frames",
    ),
    "uint16 image": (_with(image=np.zeros((2, 6, 8), np.uint16)), "'image' is uint16"),
    "image size": (_with(image=np.zeros((2, 6, 7), np.uint8)), r"expected uint8 \(2, 6, 8\)"),
    "timestamps": (_with(timestamps_s=np.zeros(3)), "expected 2 finite floats"),
    "nan timestamp": (_with(timestamps_s=np.array([0.0, np.nan])), "expected 2 finite floats"),
    "nan intrinsics": (
        _with(intrinsics=np.array([8, 6, np.nan, 5.0, 3.5, 2.5])),
        "non-finite intrinsics",
    ),
    "inf distortion": (
        _with(distortion=np.array([np.inf, 0.0, 0.0, 0.0])),
        "non-finite intrinsics or distortion",
    ),
    "intrinsics shape": (_with(intrinsics=np.array([5.0, 5.0, 3.5, 2.5])), "expected 6 floats"),
    "intrinsics size": (
        _with(intrinsics=np.array([640, 576, 5.0, 5.0, 3.5, 2.5])),
        "intrinsics are for 640x576 but the images are 8x6",
    ),
    "zero focal": (_with(intrinsics=np.array([8, 6, 0.0, 5.0, 3.5, 2.5])), "must be positive"),
    "distortion length": (_with(distortion=np.zeros(3)), "expected 0, 4, 5, 8, 12 or 14"),
    "camera not json": (_with(camera=np.array("{oops")), "'camera' is not the recorded"),
    "no camera": (_with(camera=None), "'camera' is not the recorded"),
    "object array": (
        _with(distortion=np.array([0.1, "x"], dtype=object)),
        "damaged or unsafe array",
    ),
}


def _one_line(exc: pytest.ExceptionInfo, path: Path) -> str:
    text = str(exc.value)
    assert "\n" not in text and str(path) in text
    return text


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_malformed_recording_is_an_input_error(tmp_path, case):
    arrays, message = BAD[case]
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(InputError, match=message) as exc:
        load_recording(path)
    text = _one_line(exc, path)
    assert "pinsa record" in text  # what to do about it
    with pytest.raises(InputError, match=message):
        ReplayCamera(path, SimClock()).connect()


def test_the_reference_arrays_are_a_valid_recording(tmp_path):
    path = tmp_path / "good.npz"
    np.savez(path, **_arrays())
    assert load_recording(path).n_frames == 2  # so each BAD case fails for its own reason


def _corrupt(path: Path) -> None:
    with Scripted() as cam:
        record_frames(cam, 2, path)
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("depth_mm.npy")
    start = info.header_offset + 30 + len(info.filename) + 40  # inside the compressed data
    data[start : start + 16] = bytes(16)
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: None, "no such recording"),
        (lambda p: p.mkdir(), "is a folder"),
        (lambda p: p.write_text("depth,image\n1,2\n"), "not a readable .npz"),
        (lambda p: p.write_bytes(b""), "not a readable .npz"),
        (
            lambda p: np.save(p.with_suffix(""), np.zeros(3)) or p.with_suffix(".npy").rename(p),
            "a single .npy array",
        ),
        (lambda p: p.write_bytes(b"PK\x03\x04" + bytes(64)), "not a readable .npz"),
        (_corrupt, "damaged or unsafe array"),
    ],
    ids=["missing", "folder", "text", "empty", "npy", "truncated zip", "corrupt member"],
)
def test_a_file_that_is_no_recording_is_an_input_error(tmp_path, make, message):
    path = tmp_path / "r.npz"
    make(path)
    with pytest.raises(InputError, match=message) as exc:
        load_recording(path)
    _one_line(exc, path)


def test_a_simulated_camera_recording_replays_and_calibrates(need_gl, tmp_path):
    from pinsa.backends.factory import open_camera
    from pinsa.perception.markers import calibrate

    config = StationConfig()
    path = tmp_path / "sim.npz"
    tap = Tap(open_camera(config, np.random.default_rng(0)))
    with tap:
        record_frames(tap, 2, path)
    with ReplayCamera(path, SimClock()) as replay:
        frame = replay.capture()
    live = tap.frames[0]
    assert frame.intrinsics == live.intrinsics and not frame.intrinsics.distorted
    assert np.abs(frame.depth_m - live.depth_m).max() <= 0.5e-3 + 1e-6
    np.testing.assert_array_equal(frame.image, live.image)
    cal = calibrate(frame.image, frame.intrinsics, config.markers, config.board)
    assert cal.markers_seen == (0, 1)


def test_a_recording_that_cannot_fit_is_refused_before_its_frames_are_captured(
    tmp_path, monkeypatch
):
    import pinsa.atomic
    from pinsa.errors import InputError

    camera = Scripted()
    # 6x8 frames: 50 take 14 KiB in the memory maps and as much in the .npz
    monkeypatch.setattr(pinsa.atomic, "free_bytes", lambda folder: 10_000)
    with camera, pytest.raises(InputError, match="needed") as err:
        record_frames(camera, 50, tmp_path / "r.npz")
    assert "\n" not in str(err.value) and camera.i == 1
    assert list(tmp_path.iterdir()) == []
