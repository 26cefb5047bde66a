"""The Azure Kinect DK depth camera through pyk4a (``[camera] backend = "kinect"``).

The camera runs the depth sensor alone (colour off) in the ``[camera.kinect] depth_mode``. A
capture reads the depth (uint16 mm, 0 invalid) and the IR image of one or more sensor frames and
turns them into a ``Frame``::

    get_capture() x frames_to_average --> depth mm, IR --> fuse_depth_mm, ir_to_uint8
        --> points = pixel_rays(device intrinsics + distortion) * depth  (pinsa.station.lens)

The intrinsics and the lens distortion are the device's factory calibration (``[camera]`` fx fy
cx cy are the simulated camera's): the Kinect's depth lens is strongly distorted, and a pinhole
back-projection is off by centimetres at the edges of the image. pyk4a's own point cloud is not
used: it needs the SDK's transformation engine, which returns nothing on a headless PC.

pyk4a (and Microsoft's Azure Kinect SDK, libk4a, which it is built on) is imported only when the
camera connects, so the rest of pinsa runs without it. Every failure of the device (not found,
unplugged, a timeout, a frame without depth or of the wrong size) is a ``HardwareError`` that says
what happened, and ``close`` releases the device after any of them.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from pinsa.backends.depthframe import frame_from_depth, fuse_depth_mm, ir_to_uint8
from pinsa.backends.kinect.config import KinectConfig
from pinsa.config import StationConfig
from pinsa.errors import HardwareError
from pinsa.station.base import Camera, Clock
from pinsa.types import Frame, Intrinsics

log = logging.getLogger(__name__)

#: (height, width) of the depth and IR images of each depth mode (Azure Kinect DK hardware spec).
DEPTH_MODE_SHAPES: dict[str, tuple[int, int]] = {
    "NFOV_UNBINNED": (576, 640),
    "NFOV_2X2BINNED": (288, 320),
    "WFOV_2X2BINNED": (512, 512),
    "WFOV_UNBINNED": (1024, 1024),
}
#: WFOV unbinned runs at 15 fps at most (the SDK refuses 30); every other mode at 30.
_MAX_FPS: dict[str, int] = {"WFOV_UNBINNED": 15}

NO_PYK4A = (
    "the kinect camera needs pyk4a and Microsoft's Azure Kinect SDK (libk4a): install the SDK, "
    "then pip install 'pinsa[kinect]' (see README 'Running on the real station')"
)


def _fmt(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


class KinectCamera(Camera):
    """An Azure Kinect DK's depth camera (see the module docstring).

    Each sensor frame waits at most ``settings.timeout_s`` (the station file knows the device;
    the ``timeout_s`` a caller passes to ``capture`` is its default, not a choice), so a capture
    of ``frames_to_average`` frames takes that many frame periods.

    Args:
        settings: the ``[camera.kinect]`` section.
        clock: the station clock (frame timestamps).
    """

    def __init__(self, settings: KinectConfig, clock: Clock) -> None:
        super().__init__()
        settings.validate()
        self.settings = settings
        self.clock = clock
        self.shape = DEPTH_MODE_SHAPES[settings.depth_mode]
        self.fps = _MAX_FPS.get(settings.depth_mode, 30)
        self.intrinsics: Intrinsics | None = None
        self.serial = ""
        self._k4a: Any = None  # the pyk4a module, once imported
        self._device: Any = None

    @property
    def _name(self) -> str:
        return f"Azure Kinect {self.settings.device_id}" + (
            f" (serial {self.serial})" if self.serial else ""
        )

    def describe(self) -> dict[str, str]:
        """Model, serial, depth mode, factory intrinsics and distortion, frames fused."""
        s = self.settings
        h, w = self.shape
        out = {
            "camera": "Azure Kinect DK (pyk4a)",
            "device": f"device_id {s.device_id}"
            + (f", serial {self.serial}" if self.serial else ""),
            "depth mode": f"{s.depth_mode} {w}x{h} at {self.fps} fps",
            "averaging": f"{s.frames_to_average} frame(s) per capture, {s.warmup_frames} dropped "
            f"at start, IR clipped at its {s.ir_clip_percentile:g}th percentile",
        }
        k = self.intrinsics
        if k is None:
            out["intrinsics"] = "not connected (read from the device's calibration)"
        else:
            out["intrinsics"] = f"fx {k.fx:.3f} fy {k.fy:.3f} cx {k.cx:.3f} cy {k.cy:.3f}"
            out["distortion"] = "k1 k2 p1 p2 k3 k4 k5 k6 = " + _fmt(k.distortion)
        return out

    # -- lifecycle -------------------------------------------------------------------------

    def _connect(self) -> None:
        try:
            import pyk4a
        except (ImportError, OSError) as exc:  # OSError: pyk4a found, libk4a not loadable
            raise HardwareError(f"{NO_PYK4A} (import pyk4a: {exc})") from None
        self._k4a = pyk4a
        s = self.settings
        config = pyk4a.Config(
            color_resolution=pyk4a.ColorResolution.OFF,
            depth_mode=pyk4a.DepthMode[s.depth_mode],
            camera_fps=pyk4a.FPS[f"FPS_{self.fps}"],
            synchronized_images_only=False,  # no colour image to synchronise with
        )
        device = pyk4a.PyK4A(config, device_id=s.device_id)
        self._device = device
        try:
            device.start()
        except pyk4a.K4AException as exc:
            self._release()
            raise HardwareError(
                f"Azure Kinect {s.device_id}: cannot open and start it ({self._why(exc)}): is it "
                "plugged in (USB 3) and powered, and is no other program (k4aviewer) using it?"
            ) from None
        try:
            self.serial = self._read_serial(device)
            self.intrinsics = self._read_calibration(device)
            for _ in range(s.warmup_frames):
                self._read(s.timeout_s)
        except BaseException:
            self._release()
            raise

    def _read_serial(self, device: Any) -> str:
        try:
            return str(device.serial)
        except self._k4a.K4AException as exc:  # only a label: the camera works without it
            log.warning("%s: no serial number (%s)", self._name, self._why(exc))
            return "unknown"

    def _read_calibration(self, device: Any) -> Intrinsics:
        depth = self._k4a.CalibrationType.DEPTH
        try:
            K = np.asarray(device.calibration.get_camera_matrix(depth), dtype=np.float64)
            dist = np.asarray(
                device.calibration.get_distortion_coefficients(depth), dtype=np.float64
            ).ravel()
        except (self._k4a.K4AException, ValueError) as exc:
            raise HardwareError(
                f"{self._name}: cannot read its factory calibration ({self._why(exc)})"
            ) from None
        if K.shape != (3, 3) or dist.shape != (8,) or not np.isfinite([*K.ravel(), *dist]).all():
            raise HardwareError(
                f"{self._name}: unusable factory calibration (camera matrix {K.shape}, "
                f"{dist.size} distortion coefficients, expected 3x3 and k1 k2 p1 p2 k3 k4 k5 k6)"
            )
        h, w = self.shape
        return Intrinsics(
            width=w,
            height=h,
            fx=float(K[0, 0]),
            fy=float(K[1, 1]),
            cx=float(K[0, 2]),
            cy=float(K[1, 2]),
            distortion=tuple(float(c) for c in dist),
        )

    def _close(self) -> None:
        self._release()

    def _release(self) -> None:
        """Stop the cameras and close the device, whatever state an error left it in."""
        device, self._device = self._device, None
        self.intrinsics = None
        if device is None:
            return
        try:
            device.stop()
        except Exception as exc:  # an unplugged device fails to stop; it must still be closed
            log.warning("%s: stop failed (%s); closing it", self._name, self._why(exc))
            try:
                if getattr(device, "opened", False):
                    device.close()
            except Exception as exc2:
                log.warning("%s: close failed too (%s)", self._name, self._why(exc2))

    # -- frames ----------------------------------------------------------------------------

    def _capture(self, timeout_s: float) -> Frame:
        intrinsics = self.intrinsics
        if self._device is None or intrinsics is None:
            raise HardwareError(f"{self._name}: the device was released; connect again")
        frames = [
            self._read(self.settings.timeout_s) for _ in range(self.settings.frames_to_average)
        ]
        irs = [ir for _, ir in frames]
        ir = irs[0] if len(irs) == 1 else np.mean(irs, axis=0, dtype=np.float32)
        return frame_from_depth(
            fuse_depth_mm(np.stack([depth for depth, _ in frames])),
            ir_to_uint8(ir, self.settings.ir_clip_percentile),
            intrinsics,
            self.clock.now_s(),
        )

    def _read(self, timeout_s: float) -> tuple[np.ndarray, np.ndarray]:
        """One sensor frame's depth (uint16 mm) and IR (uint16), checked."""
        k4a = self._k4a
        timeout_ms = max(1, math.ceil(timeout_s * 1000.0))  # pyk4a takes integer milliseconds
        try:
            capture = self._device.get_capture(timeout=timeout_ms)
            depth, ir = capture.depth, capture.ir
        except k4a.K4ATimeoutException:
            raise HardwareError(
                f"{self._name}: no frame within {timeout_s:g} s (is the depth sensor running? "
                "raise [camera.kinect] timeout_s if the USB bus is busy)"
            ) from None
        except k4a.K4AException as exc:
            raise HardwareError(
                f"{self._name}: lost while reading a frame ({self._why(exc)}): unplugged or "
                "powered off? Check the USB 3 cable and the power supply"
            ) from None
        for name, image in (("depth", depth), ("IR", ir)):
            if image is None:
                raise HardwareError(
                    f"{self._name}: a capture came without its {name} image (is the depth mode "
                    f"{self.settings.depth_mode} running?)"
                )
            image = np.asarray(image)
            if image.shape != self.shape or image.dtype != np.uint16:
                raise HardwareError(
                    f"{self._name}: the {name} image is {image.dtype} {image.shape}, expected "
                    f"uint16 {self.shape} for {self.settings.depth_mode}"
                )
        return np.asarray(depth), np.asarray(ir)

    @staticmethod
    def _why(exc: BaseException) -> str:
        text = str(exc).strip()
        return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def open_kinect(config: StationConfig, clock: Clock) -> KinectCamera:
    """The station's Azure Kinect (``[camera.kinect]``), not yet connected.

    Example:
        >>> from pinsa.station.base import WallClock
        >>> cam = open_kinect(StationConfig(), WallClock())
        >>> cam.describe()["depth mode"]
        'NFOV_UNBINNED 640x576 at 30 fps'
    """
    return KinectCamera(config.camera.kinect, clock)
