"""Simulated Azure Kinect class depth camera: MuJoCo depth and IR-like renders plus a noise model.

The camera renders the scene's ``depth_camera`` (intrinsics and pose from ``[camera]``) headless
with ``mujoco.Renderer``: a depth pass (metric z-depth, MuJoCo's reverse-z buffer undone by the
renderer) and a colour pass turned grey as the IR image (the headlight sits at the camera, as
the Kinect's IR illuminator does). ``DepthNoise`` (``[noise]``) then applies, per frame and
seeded:

1. Gaussian depth noise ``sigma(z) = sigma_m_at_1m * (z / 1 m) ** sigma_exponent`` (time-of-
   flight noise grows with distance; ~1.5 mm at 1 m by default).
2. Quantisation to ``quantize_m`` (the Kinect reports integer millimetres).
3. Flying pixels: at depth edges (3x3 neighbourhood spanning more than ``edge_threshold_m``) a
   fraction of pixels report a depth mixed between the near and far side, as ToF pixels that
   see both do.
4. Invalid pixels: out of the operating range, plus a random ``invalid_fraction``, report 0.

``average_frames`` > 1 averages that many noisy frames (each valid sample counted; a pixel is
invalid only when no frame saw it) and costs that many frame periods on the clock. The output
follows pyk4a: depth along the optical axis and an (H, W, 3) cloud in the OpenCV camera frame
back-projected with the intrinsics, 0 where invalid.
"""

from __future__ import annotations

import functools
import os

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter, minimum_filter

from pinsa.config import DepthNoise
from pinsa.errors import HardwareError
from pinsa.geometry import apply, invert
from pinsa.sim.faults import FaultInjector
from pinsa.sim.scene import SimScene
from pinsa.station.base import Camera, SimClock
from pinsa.station.layout import CameraConfig, intrinsics_of, marker_corners_m
from pinsa.types import Frame, Intrinsics

F32 = NDArray[np.float32]


def noise_sigma_m(noise: DepthNoise, depth_m: NDArray[np.floating]) -> NDArray[np.float64]:
    """Depth noise standard deviation at each depth."""
    return noise.sigma_m_at_1m * np.power(np.asarray(depth_m, dtype=float), noise.sigma_exponent)


def apply_noise(noise: DepthNoise, depth_m: NDArray[np.floating], rng: np.random.Generator) -> F32:
    """Turn one exact depth image into what the sensor reports (see module docstring).

    Args:
        noise: the ``[noise]`` section.
        depth_m: (H, W) exact z-depth, metres (any value outside the range is invalid).
        rng: the camera's generator.

    Returns:
        (H, W) float32 depth, 0 where invalid.
    """
    z = np.asarray(depth_m, dtype=float)
    in_range = (z >= noise.min_range_m) & (z <= noise.max_range_m)
    near, far, edge = _edges(z, in_range, noise.edge_threshold_m)
    edge_idx = np.flatnonzero(edge)
    total = np.zeros_like(z)
    count = np.zeros(z.shape, dtype=np.int32)
    for _ in range(noise.average_frames):
        zk = z + noise_sigma_m(noise, z) * rng.standard_normal(z.shape)
        if noise.flying_pixel_fraction > 0 and len(edge_idx):
            fly = edge_idx[rng.random(len(edge_idx)) < noise.flying_pixel_fraction]
            mix = rng.random(len(fly))
            flat = zk.reshape(-1)
            flat[fly] = near.flat[fly] + mix * (far.flat[fly] - near.flat[fly])
        if noise.quantize_m > 0:
            zk = np.round(zk / noise.quantize_m) * noise.quantize_m
        ok = (zk >= noise.min_range_m) & (zk <= noise.max_range_m) & in_range
        if noise.invalid_fraction > 0:
            ok &= rng.random(z.shape) >= noise.invalid_fraction
        total += np.where(ok, zk, 0.0)
        count += ok
    out = np.where(count > 0, total / np.maximum(count, 1), 0.0)
    return out.astype(np.float32)


def _edges(
    z: NDArray[np.float64], valid: NDArray[np.bool_], threshold_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """3x3 nearest and farthest valid depth around each pixel, and where they differ a lot."""
    big = np.where(valid, z, np.inf)
    small = np.where(valid, z, -np.inf)
    near = minimum_filter(big, size=3, mode="nearest")
    far = maximum_filter(small, size=3, mode="nearest")
    edge = valid & np.isfinite(near) & np.isfinite(far) & (far - near > threshold_m)
    return np.where(edge, near, z), np.where(edge, far, z), edge


def backproject(depth_m: NDArray[np.floating], intrinsics: Intrinsics) -> F32:
    """(H, W, 3) OpenCV camera-frame points from z-depth, 0 where the depth is 0."""
    h, w = intrinsics.height, intrinsics.width
    u = (np.arange(w, dtype=np.float64) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(h, dtype=np.float64) - intrinsics.cy) / intrinsics.fy
    z = np.asarray(depth_m, dtype=np.float64)
    pts = np.empty((h, w, 3), dtype=np.float32)
    pts[..., 0] = u[None, :] * z
    pts[..., 1] = v[:, None] * z
    pts[..., 2] = z
    return pts


class SimCamera(Camera):
    """The depth camera of the simulated station, rendering a ``SimScene``.

    Args:
        scene: the station scene (``pinsa.sim.scene.SimScene``); the camera renders its state.
        camera: the ``[camera]`` section (resolution, intrinsics, frame rate).
        noise: the ``[noise]`` section.
        clock: the station clock; each frame advances it by ``1 / fps``.
        rng: the camera's own generator (noise).
        faults: injected camera faults (``pinsa.sim.faults.FaultInjector``); None: a healthy
            camera.
    """

    def __init__(
        self,
        scene: SimScene,
        camera: CameraConfig,
        noise: DepthNoise,
        clock: SimClock,
        rng: np.random.Generator,
        faults: FaultInjector | None = None,
    ) -> None:
        super().__init__()
        self.scene = scene
        self.camera_cfg = camera
        self.noise = noise
        self.clock = clock
        self.rng = rng
        self.faults = faults
        self.intrinsics = intrinsics_of(camera)
        self._renderer: mujoco.Renderer | None = None
        self._uploaded_version = -1

    def _connect(self) -> None:
        try:
            self._renderer = mujoco.Renderer(
                self.scene.model, height=self.camera_cfg.height, width=self.camera_cfg.width
            )
        except Exception as exc:  # GL backends fail with many exception types
            gl = os.environ.get("MUJOCO_GL", "")
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise HardwareError(
                f"SimCamera: cannot start MuJoCo's OpenGL context (MUJOCO_GL={gl!r}: {first}); "
                "set MUJOCO_GL=egl (headless GPU/EGL) before Python starts"
            ) from None
        # The renderer's context was built from the model as it is now.
        self._uploaded_version = self.scene.hfield_version

    def _close(self) -> None:
        r = self._renderer
        self._renderer = None
        if r is not None:
            r.close()

    def _sync_hfield(self) -> None:
        """Upload the dough hfield to the GL context when the scene rewrote it."""
        if self._uploaded_version == self.scene.hfield_version:
            return
        r = self._renderer
        # mujoco.Renderer keeps its GL and mjr contexts private; the upload needs both.
        gl = getattr(r, "_gl_context", None)
        ctx = getattr(r, "_mjr_context", None)
        if ctx is None:
            raise HardwareError("SimCamera: the renderer has no MuJoCo render context")
        if gl is not None:
            gl.make_current()
        mujoco.mjr_uploadHField(self.scene.model, ctx, self.scene.hfield_id)
        self._uploaded_version = self.scene.hfield_version

    def render_exact(self) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:
        """Noise-free z-depth (metres, far plane where nothing is hit) and RGB of the scene now.

        Raises:
            HardwareError: the camera is not connected.
        """
        r = self._renderer
        if r is None:
            raise HardwareError("SimCamera: render before connect()")
        self._sync_hfield()
        r.update_scene(self.scene.data, camera=self.scene.camera_id)
        r.enable_depth_rendering()
        depth = np.array(r.render(), dtype=np.float32)
        r.disable_depth_rendering()
        rgb = np.array(r.render(), dtype=np.uint8)
        return depth, rgb

    def _capture(self, timeout_s: float) -> Frame:
        import cv2

        if self.faults is not None:
            self.faults.capture_timeout(timeout_s)
        depth_true, rgb = self.render_exact()
        depth = apply_noise(self.noise, depth_true, self.rng)
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float64)
        if self.noise.ir_sigma > 0:
            grey += self.noise.ir_sigma * self.rng.standard_normal(grey.shape)
        image = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
        if self.faults is not None:
            # after the sensor's own noise, from the injector's generator: the camera's stream
            # is the same with or without faults
            depth, empty = self.faults.corrupt_depth(
                depth, functools.partial(noise_sigma_m, self.noise)
            )
            image = self.faults.corrupt_image(image, empty, self.markers_px)
        self.clock.advance(self.noise.average_frames / self.camera_cfg.fps)
        return Frame(
            depth_m=depth,
            points_m=backproject(depth, self.intrinsics),
            image=image,
            intrinsics=self.intrinsics,
            timestamp_s=self.clock.now_s(),
        )

    def markers_px(self) -> list[tuple[str, NDArray[np.float64]]]:
        """The board and base markers' black squares in the image, true poses, (4, 2) pixels."""
        mk = self.scene.cfg.markers
        T_camera_world = invert(self.scene.T_world_camera)
        out = []
        for name, world in (
            ("board", apply(self.scene.T_world_board, marker_corners_m(mk.board))),
            ("base", marker_corners_m(mk.base)),
        ):
            p = apply(T_camera_world, world)
            uv = p[:, :2] / p[:, 2:3]
            px = uv * [self.intrinsics.fx, self.intrinsics.fy] + [
                self.intrinsics.cx,
                self.intrinsics.cy,
            ]
            out.append((name, px))
        return out
