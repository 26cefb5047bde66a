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

Per frame the generator draws, in order: per averaged frame the depth Gaussian, which edge
pixels fly and their mix, and the invalid pixels; then the IR image's Gaussian. Those draws are
fixed; the work around them is cut without changing a bit of the result: a camera keeps its
last frame's depth edges (``depth_edges``) and re-tests only around the pixels whose exact depth
changed (between scans, the dough), the back-projection's pixel rays are computed once per
intrinsics (``pixel_rays``), and the arithmetic runs in place.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass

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


@dataclass(frozen=True, eq=False)
class DepthEdges:
    """The depth edges of one exact depth image: where flying pixels appear and what they mix.

    Attributes:
        depth_m: (H, W) the exact depth they were found in, a copy (float32 when the image was,
            float64 otherwise).
        in_range: (H, W) the pixels within the operating range.
        index: (E,) flat indices of the edge pixels, ascending.
        near_m: (E,) nearest valid depth in each edge pixel's 3x3 neighbourhood.
        far_m: (E,) farthest valid depth there.
        settings: the ``(min_range_m, max_range_m, edge_threshold_m)`` they were found with.
    """

    depth_m: NDArray[np.floating]
    in_range: NDArray[np.bool_]
    index: NDArray[np.intp]
    near_m: NDArray[np.float64]
    far_m: NDArray[np.float64]
    settings: tuple[float, float, float]


def depth_edges(
    noise: DepthNoise, depth_m: NDArray[np.floating], previous: DepthEdges | None = None
) -> DepthEdges:
    """The depth edges of an exact depth image (module docstring, item 3).

    A pixel's edge test reads only its 3x3 neighbourhood, so given the edges of an earlier image
    only the pixels within one of a changed pixel are tested again: a camera passes its last
    frame's edges, and between scans only the dough changes depth.

    Args:
        noise: the ``[noise]`` section (operating range and edge threshold).
        depth_m: (H, W) exact z-depth, metres.
        previous: the edges of an earlier image, or None.

    Returns:
        The edges; the same whatever ``previous`` is (it only saves work).
    """
    a = np.asarray(depth_m)
    # float32 renders stay float32: the filters' minima and maxima are exact in either type
    z: NDArray[np.floating] = np.array(a, dtype=np.float32 if a.dtype == np.float32 else np.float64)
    settings = (noise.min_range_m, noise.max_range_m, noise.edge_threshold_m)
    h, w = z.shape
    if (
        previous is None
        or previous.settings != settings
        or previous.depth_m.shape != z.shape
        or previous.depth_m.dtype != z.dtype
    ):
        in_range, index, near, far = _edges_in(z, settings, 0, h, 0, w)
        return DepthEdges(z, in_range, index, near, far, settings)
    bits = f"u{z.itemsize}"  # compared bit for bit: -0.0 is not 0.0 there, a NaN is itself
    changed = z.view(bits) != previous.depth_m.view(bits)
    rows = np.flatnonzero(changed.any(axis=1))
    if rows.size == 0:
        return previous
    cols = np.flatnonzero(changed.any(axis=0))
    r0, r1 = max(int(rows[0]) - 1, 0), min(int(rows[-1]) + 2, h)
    c0, c1 = max(int(cols[0]) - 1, 0), min(int(cols[-1]) + 2, w)
    in_box, index, near, far = _edges_in(z, settings, r0, r1, c0, c1)
    in_range = previous.in_range.copy()
    in_range[r0:r1, c0:c1] = in_box
    r, c = np.divmod(previous.index, w)
    kept = (r < r0) | (r >= r1) | (c < c0) | (c >= c1)
    index = np.concatenate([previous.index[kept], index])
    order = np.argsort(index, kind="stable")
    return DepthEdges(
        z,
        in_range,
        index[order],
        np.concatenate([previous.near_m[kept], near])[order],
        np.concatenate([previous.far_m[kept], far])[order],
        settings,
    )


def _edges_in(
    z: NDArray[np.floating],
    settings: tuple[float, float, float],
    r0: int,
    r1: int,
    c0: int,
    c1: int,
) -> tuple[NDArray[np.bool_], NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """The edge test on the box ``[r0, r1) x [c0, c1)`` of the image.

    Returns:
        The box's in-range mask, and its edge pixels: flat image indices (ascending), the
        nearest and the farthest valid depth in their 3x3 neighbourhood.
    """
    # the range as float64 scalars: a Python float would compare with float32 depths in float32
    lo, hi, threshold_m = np.float64(settings[0]), np.float64(settings[1]), settings[2]
    h, w = z.shape
    # the filters read one pixel around the box (the image's own border repeats, as on the
    # whole image with mode "nearest")
    wr0, wr1, wc0, wc1 = max(r0 - 1, 0), min(r1 + 1, h), max(c0 - 1, 0), min(c1 + 1, w)
    zw = z[wr0:wr1, wc0:wc1]
    valid = (zw >= lo) & (zw <= hi)
    near = minimum_filter(np.where(valid, zw, np.inf), size=3, mode="nearest")
    far = maximum_filter(np.where(valid, zw, -np.inf), size=3, mode="nearest")
    box = (slice(r0 - wr0, r1 - wr0), slice(c0 - wc0, c1 - wc0))
    valid, near, far = valid[box], near[box], far[box]
    spread = far.astype(np.float64) - near  # in float64, as the noise model reads depths
    edge = valid & np.isfinite(near) & np.isfinite(far) & (spread > threshold_m)
    rr, cc = np.nonzero(edge)
    return (
        valid,
        (rr + r0) * w + (cc + c0),
        near[edge].astype(np.float64),
        far[edge].astype(np.float64),
    )


def apply_noise(
    noise: DepthNoise,
    depth_m: NDArray[np.floating],
    rng: np.random.Generator,
    edges: DepthEdges | None = None,
) -> F32:
    """Turn one exact depth image into what the sensor reports (see module docstring).

    Args:
        noise: the ``[noise]`` section.
        depth_m: (H, W) exact z-depth, metres (any value outside the range is invalid).
        rng: the camera's generator.
        edges: ``depth_edges(noise, depth_m)`` when the caller keeps them from frame to frame;
            None: found here.

    Returns:
        (H, W) float32 depth, 0 where invalid.
    """
    if edges is None:
        edges = depth_edges(noise, depth_m)
    z = np.asarray(depth_m, dtype=float)
    sigma = noise_sigma_m(noise, z)
    n_edges = len(edges.index)
    total = np.zeros_like(z)
    count = np.zeros(z.shape, dtype=np.int32)
    for _ in range(noise.average_frames):
        zk = rng.standard_normal(z.shape)
        zk *= sigma
        zk += z
        if noise.flying_pixel_fraction > 0 and n_edges:
            fly = rng.random(n_edges) < noise.flying_pixel_fraction
            mix = rng.random(int(np.count_nonzero(fly)))
            near, far = edges.near_m[fly], edges.far_m[fly]
            zk.reshape(-1)[edges.index[fly]] = near + mix * (far - near)
        if noise.quantize_m > 0:
            zk /= noise.quantize_m
            np.round(zk, out=zk)
            zk *= noise.quantize_m
        ok = zk >= noise.min_range_m
        ok &= zk <= noise.max_range_m
        ok &= edges.in_range
        if noise.invalid_fraction > 0:
            ok &= rng.random(z.shape) >= noise.invalid_fraction
        total += np.where(ok, zk, 0.0)
        count += ok
    if noise.average_frames > 1:
        # a pixel seen once keeps its sample (x / 1 is x), one never seen its 0
        np.divide(total, count, out=total, where=count > 1)
    return total.astype(np.float32)


def ir_image(
    rgb: NDArray[np.uint8], ir_sigma: float, rng: np.random.Generator
) -> NDArray[np.uint8]:
    """The IR image the sensor reports: the colour render in grey plus Gaussian noise.

    Args:
        rgb: (H, W, 3) colour render.
        ir_sigma: the noise's standard deviation, grey levels (``[noise] ir_sigma``).
        rng: the camera's generator.

    Returns:
        (H, W) grey levels, rounded and clipped to 0-255.
    """
    import cv2

    grey: NDArray[np.uint8] = np.asarray(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    if ir_sigma == 0:
        return grey  # whole levels in 0-255 already
    ir = rng.standard_normal(grey.shape)
    ir *= ir_sigma
    ir += grey
    np.rint(ir, out=ir)
    np.clip(ir, 0, 255, out=ir)
    return ir.astype(np.uint8)


@functools.lru_cache(maxsize=8)
def pixel_rays(intrinsics: Intrinsics) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each pixel column's ``x / z`` and each row's ``y / z`` on the ideal pinhole.

    Returns:
        (W,) and (H, 1) read-only arrays (shared between calls).
    """
    u = (np.arange(intrinsics.width, dtype=np.float64) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height, dtype=np.float64) - intrinsics.cy) / intrinsics.fy
    v = v[:, None]
    u.flags.writeable = False
    v.flags.writeable = False
    return u, v


def backproject(depth_m: NDArray[np.floating], intrinsics: Intrinsics) -> F32:
    """(H, W, 3) OpenCV camera-frame points from z-depth, 0 where the depth is 0."""
    z = np.asarray(depth_m)
    u, v = pixel_rays(intrinsics)
    pts = np.empty((intrinsics.height, intrinsics.width, 3), dtype=np.float32)
    # products in float64, each rounded once to float32
    np.multiply(z, u, out=pts[..., 0], casting="same_kind")
    np.multiply(z, v, out=pts[..., 1], casting="same_kind")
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
        # the last frame's depth edges: the next frame re-tests only where the depth changed
        self._edges: DepthEdges | None = None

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
        if self.faults is not None:
            self.faults.capture_timeout(timeout_s)
        depth_true, rgb = self.render_exact()
        self._edges = depth_edges(self.noise, depth_true, self._edges)
        depth = apply_noise(self.noise, depth_true, self.rng, self._edges)
        image = ir_image(rgb, self.noise.ir_sigma, self.rng)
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
