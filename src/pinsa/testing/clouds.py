"""Synthetic depth clouds: a pinhole camera looking at the board, a dough height field and clutter.

Used by the perception tests, the benchmark and ``examples/segment_cloud.py``; it depends only on
a plain height array, not on the dough physics. The model (stated assumptions, not a datasheet):

- one ray per pixel through the pixel centre: a pinhole, or through the lens when the
  intrinsics carry a distortion (``pinsa.station.lens.pixel_rays``);
- surfaces: the board (a slab ``table_drop_m`` thick, top at z = 0) on an endless table,
  axis-aligned clutter boxes, and the dough height field (bilinear between cells, 0 outside
  the grid); rays that hit nothing within ``max_range_m`` are invalid;
- Gaussian depth noise along the ray with sigma ``noise_m * depth / 1 m`` (grows with distance);
- flying pixels: at depth edges a fraction of pixels take a depth between theirs and the
  neighbour's, as a time-of-flight sensor mixes the two returns;
- outliers: a fraction of valid pixels get a depth drawn uniformly in front of the true surface;
- dropouts: a fraction of pixels reported as invalid (all zeros, as pyk4a does).

Example:
    >>> import numpy as np
    >>> T, K = default_view()
    >>> x = y = np.linspace(-0.1, 0.1, 101)
    >>> h = dome_heights(x, y, peak_m=0.05)
    >>> cloud = render_cloud(h, x, y, T, K, np.random.default_rng(0))
    >>> cloud.shape, cloud.dtype
    ((576, 640, 3), dtype('float32'))
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.config import BoardConfig, CameraConfig
from pinsa.errors import InputError
from pinsa.geometry import check_transform, invert, look_at, make_transform, rot_z
from pinsa.station.lens import pixel_rays
from pinsa.types import Intrinsics

F64 = NDArray[np.float64]

# A clutter box: (xmin, xmax, ymin, ymax, zmin, zmax) in the board frame, metres.
Box = tuple[float, float, float, float, float, float]

#: Things around a real board, all outside the default ROI: the robot base (behind the board,
#: taller than the dough), a bowl on the table to the side, a scraper lying on the board's edge.
DEFAULT_CLUTTER: tuple[Box, ...] = (
    (-0.53, -0.37, -0.08, 0.08, -0.03, 0.25),
    (-0.05, 0.10, 0.27, 0.40, -0.03, 0.07),
    (0.23, 0.29, -0.24, -0.12, 0.0, 0.012),
)


@dataclass(frozen=True)
class Artifacts:
    """Sensor artefacts added by ``render_cloud``; all fractions are of the image's pixels.

    Attributes:
        dropout: pixels reported invalid at random.
        outliers: valid pixels whose depth is redrawn uniformly between ``max(0.3 m, 0.3 d)`` and
            the true depth ``d``: points floating in front of the surface.
        flying: fraction of depth-edge pixels (a 4-neighbour more than 1 cm further or nearer)
            that take a depth mixed between theirs and the neighbour's.
    """

    dropout: float = 0.01
    outliers: float = 0.001
    flying: float = 0.5


def default_view(
    camera: CameraConfig | None = None, board: BoardConfig | None = None
) -> tuple[F64, Intrinsics]:
    """The station's camera pose in the board frame and its intrinsics (shipped defaults).

    Args:
        camera: the camera section; ``CameraConfig()`` when None.
        board: the board section (its world pose); ``BoardConfig()`` when None.

    Returns:
        ``(T_board_camera, intrinsics)``.
    """
    camera = camera or CameraConfig()
    board = board or BoardConfig()
    T_world_camera = look_at(camera.position_world_m, camera.target_world_m)
    T_world_board = make_transform(rot_z(np.radians(board.yaw_deg)), board.origin_world_m)
    K = Intrinsics(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)
    return invert(T_world_board) @ T_world_camera, K


def dome_heights(
    x_m: ArrayLike,
    y_m: ArrayLike,
    *,
    center_xy_m: tuple[float, float] = (0.0, 0.0),
    semi_axes_m: tuple[float, float] = (0.08, 0.055),
    yaw_rad: float = 0.0,
    peak_m: float = 0.05,
    exponent: float = 0.6,
    lumps: int = 0,
    rng: np.random.Generator | None = None,
) -> F64:
    """An oblong dough dome ``peak * (1 - q)^exponent`` on a grid, q the elliptic radius squared.

    Args:
        x_m: (nx,) cell-centre x coordinates, board frame.
        y_m: (ny,) cell-centre y coordinates.
        center_xy_m: dome centre.
        semi_axes_m: semi-axes along the dome's own x (the spine) and y.
        yaw_rad: spine direction about board z.
        peak_m: height at the centre (before lumps).
        exponent: 0.5 is an ellipsoid (vertical rim); smaller is flatter on top and steeper at
            the rim, larger is more conical.
        lumps: number of smooth random bumps (±15 % of the height, 1.5-3 cm wide); needs ``rng``.
        rng: generator for the lumps.

    Returns:
        (ny, nx) heights in metres, >= 0, row = y and column = x.
    """
    X, Y = np.meshgrid(np.asarray(x_m, float), np.asarray(y_m, float))
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    dx, dy = X - center_xy_m[0], Y - center_xy_m[1]
    u, v = c * dx + s * dy, -s * dx + c * dy
    q = (u / semi_axes_m[0]) ** 2 + (v / semi_axes_m[1]) ** 2
    h = peak_m * np.clip(1.0 - q, 0.0, None) ** exponent
    if lumps:
        if rng is None:
            raise InputError("dome_heights: lumps need an rng")
        gain = np.ones_like(h)
        for _ in range(lumps):
            cu = rng.uniform(-0.7, 0.7) * semi_axes_m[0]
            cv = rng.uniform(-0.7, 0.7) * semi_axes_m[1]
            width = rng.uniform(0.015, 0.03)
            gain += rng.uniform(-0.15, 0.15) * np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / width**2)
        h *= np.clip(gain, 0.5, None)
    return h


def view_from(
    tilt_deg: float,
    distance_m: float,
    *,
    azimuth_deg: float = 0.0,
    target_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> F64:
    """A board-frame camera pose ``distance_m`` from ``target_m``, ``tilt_deg`` off vertical.

    The camera looks at ``target_m`` from the side ``azimuth_deg`` about board z from +x (0: the
    camera stands over board +x, as the station's does), with board z up in the image.

    Args:
        tilt_deg: angle of the optical axis from straight down, degrees (0 < tilt < 90).
        distance_m: distance from the target along the optical axis.
        azimuth_deg: which side the camera stands on.
        target_m: the board-frame point the optical axis goes through.

    Returns:
        ``T_board_camera``.

    Raises:
        InputError: a tilt outside (0, 90) degrees or a distance that is not positive.

    Example:
        >>> T = view_from(30.0, 1.0)
        >>> [round(float(v), 3) for v in T[:3, 3]]
        [0.5, 0.0, 0.866]
    """
    if not (0.0 < tilt_deg < 90.0 and distance_m > 0.0):
        raise InputError(
            f"view_from: need 0 < tilt_deg < 90 and distance_m > 0, got {tilt_deg}, {distance_m}"
        )
    t, a = np.radians(tilt_deg), np.radians(azimuth_deg)
    offset = distance_m * np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])
    return look_at(np.asarray(target_m, dtype=float) + offset, target_m)


def _rays(intrinsics: Intrinsics) -> F64:
    """(H, W, 3) camera-frame ray directions with unit z through every pixel centre.

    Through the lens (``pinsa.station.lens.pixel_rays``) when the intrinsics carry a
    distortion; a pinhole's rays are computed here, exactly as before lenses were modelled.
    """
    if intrinsics.distorted:
        return pixel_rays(intrinsics).astype(np.float64)
    u = (np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy
    rays = np.ones((intrinsics.height, intrinsics.width, 3))
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    return rays


def _bilinear(h: F64, x0: float, y0: float, step: float, x: F64, y: F64) -> F64:
    """Bilinear lookup of the height field ``h`` (regular grid) at (x, y); 0 off the grid."""
    fx = (x - x0) / step
    fy = (y - y0) / step
    ny, nx = h.shape
    inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    out = np.zeros_like(x)
    fx, fy = fx[inside], fy[inside]
    i = np.minimum(fy.astype(np.intp), ny - 2)
    j = np.minimum(fx.astype(np.intp), nx - 2)
    a, b = fy - i, fx - j
    out[inside] = (1 - a) * ((1 - b) * h[i, j] + b * h[i, j + 1]) + a * (
        (1 - b) * h[i + 1, j] + b * h[i + 1, j + 1]
    )
    return out


def _hit_height_field(h: F64, x_m: F64, y_m: F64, origin: F64, dirs: F64, step_m: float) -> F64:
    """Ray parameter t (camera depth) of the first hit of each ray with the height field, or inf.

    Marches each ray downwards in height steps of ``step_m`` from the field's top to z = 0 and
    interpolates the crossing linearly between the last sample above and the first below.
    """
    t_hit = np.full(dirs.shape[0], np.inf)
    top = float(h.max())
    if top <= 0.0 or x_m.size < 2 or y_m.size < 2:
        return t_hit
    dz = dirs[:, 2]
    down = dz < -1e-9
    # Only rays whose descent from z=top to z=0 passes over the dough's bounding box need marching.
    occ_y, occ_x = np.nonzero(h > 0)
    step = float(x_m[1] - x_m[0])
    bx0, bx1 = x_m[occ_x.min()] - step, x_m[occ_x.max()] + step
    by0, by1 = y_m[occ_y.min()] - step, y_m[occ_y.max()] + step
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = (top - origin[2]) / dz
        t_bot = -origin[2] / dz
    xs_top = origin[0] + t_top * dirs[:, 0]
    xs_bot = origin[0] + t_bot * dirs[:, 0]
    ys_top = origin[1] + t_top * dirs[:, 1]
    ys_bot = origin[1] + t_bot * dirs[:, 1]
    cand = (
        down
        & (np.maximum(xs_top, xs_bot) >= bx0)
        & (np.minimum(xs_top, xs_bot) <= bx1)
        & (np.maximum(ys_top, ys_bot) >= by0)
        & (np.minimum(ys_top, ys_bot) <= by1)
    )
    idx = np.flatnonzero(cand)
    if idx.size == 0:
        return t_hit
    d = dirs[idx]
    n_steps = int(np.ceil(top / step_m)) + 1
    z_levels = np.linspace(top, 0.0, n_steps)
    prev_f = None
    prev_t = None
    found = np.zeros(idx.size, dtype=bool)
    result = np.full(idx.size, np.inf)
    for z in z_levels:
        t = (z - origin[2]) / d[:, 2]
        f = z - _bilinear(
            h, float(x_m[0]), float(y_m[0]), step, origin[0] + t * d[:, 0], origin[1] + t * d[:, 1]
        )
        if prev_f is not None and prev_t is not None:
            crossed = (~found) & (f <= 0.0)
            if np.any(crossed):
                # The ray was above the surface at the previous level and is below it now.
                w = prev_f[crossed] / (prev_f[crossed] - f[crossed])
                result[crossed] = prev_t[crossed] + w * (t[crossed] - prev_t[crossed])
                found |= crossed
        prev_f, prev_t = f, t
    t_hit[idx] = result
    return t_hit


def _hit_boxes(origin: F64, dirs: F64, boxes: Sequence[Box]) -> F64:
    """Ray parameter of the nearest entry into any of the axis-aligned boxes (slab test), or inf."""
    t_best = np.full(dirs.shape[0], np.inf)
    # A tiny same-sign stand-in for zero components keeps the slab arithmetic free of 0/0.
    safe = np.where(np.abs(dirs) < 1e-12, np.copysign(1e-12, dirs), dirs)
    inv = [1.0 / safe[:, k] for k in range(3)]
    for box in boxes:
        t_near = np.zeros(dirs.shape[0])
        t_far = np.full(dirs.shape[0], np.inf)
        for k in range(3):
            t1 = (box[2 * k] - origin[k]) * inv[k]
            t2 = (box[2 * k + 1] - origin[k]) * inv[k]
            t_near = np.maximum(t_near, np.minimum(t1, t2))
            t_far = np.minimum(t_far, np.maximum(t1, t2))
        hit = (t_near <= t_far) & (t_near > 0)
        t_best = np.where(hit & (t_near < t_best), t_near, t_best)
    return t_best


def render_depth(
    heights_m: ArrayLike,
    x_m: ArrayLike,
    y_m: ArrayLike,
    T_board_camera: ArrayLike,
    intrinsics: Intrinsics,
    *,
    clutter: Sequence[Box] = DEFAULT_CLUTTER,
    board_size_m: tuple[float, float] = BoardConfig().size_m,
    table_drop_m: float = 0.02,
    max_range_m: float = 3.8,
    step_m: float = 0.0005,
) -> F64:
    """Noise-free depth image (along the optical axis, metres; 0 where nothing is hit).

    Args:
        heights_m: (ny, nx) dough heights above the board, row = y and column = x.
        x_m: (nx,) evenly spaced cell-centre x coordinates, board frame.
        y_m: (ny,) cell-centre y coordinates, the same spacing.
        T_board_camera: camera pose in the board frame.
        intrinsics: the depth camera.
        clutter: boxes in the board frame.
        board_size_m: board extent, centred on the origin; the table is around it.
        table_drop_m: the table lies this far below the board surface.
        max_range_m: the sensor's range; further returns are invalid.
        step_m: height step of the ray march through the dough.

    Returns:
        (H, W) float64 depth.

    Raises:
        InputError: inconsistent grid shapes or a bad transform.
    """
    T = check_transform(T_board_camera, "render_depth: T_board_camera")
    h = np.asarray(heights_m, dtype=float)
    xs = np.asarray(x_m, dtype=float)
    ys = np.asarray(y_m, dtype=float)
    if h.ndim != 2 or h.shape != (ys.size, xs.size):
        raise InputError(
            f"render_depth: heights_m has shape {h.shape}, expected (len(y_m), len(x_m)) = "
            f"({ys.size}, {xs.size})"
        )
    if xs.size >= 2 and ys.size >= 2:
        steps = np.concatenate([np.diff(xs), np.diff(ys)])
        if not np.allclose(steps, steps[0], rtol=1e-6, atol=1e-9) or steps[0] <= 0:
            raise InputError("render_depth: x_m and y_m must be increasing with one common step")
    rays = _rays(intrinsics).reshape(-1, 3)
    origin = T[:3, 3]
    dirs = rays @ T[:3, :3].T  # board-frame direction; the ray parameter is the camera depth
    dz = dirs[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = (-table_drop_m - origin[2]) / dz
    t = np.where(dz < -1e-9, t_table, np.inf)
    # The board is a slab on the table, so its edges show as well as its top.
    hx, hy = board_size_m[0] / 2, board_size_m[1] / 2
    board: Box = (-hx, hx, -hy, hy, -table_drop_m, 0.0)
    t = np.minimum(t, _hit_boxes(origin, dirs, (board, *clutter)))
    t = np.minimum(t, _hit_height_field(h, xs, ys, origin, dirs, step_m))
    t = np.where(np.isfinite(t) & (t > 0) & (t <= max_range_m), t, 0.0)
    return t.reshape(intrinsics.height, intrinsics.width)


def _add_flying(depth: F64, fraction: float, rng: np.random.Generator) -> None:
    """Mix depths across depth edges in place (see ``Artifacts.flying``)."""
    if fraction <= 0:
        return
    nb = np.zeros_like(depth)
    edge = np.zeros(depth.shape, dtype=bool)
    # Right and down neighbours; either side of an edge may be the one that flies.
    for axis in (0, 1):
        a = depth
        b = np.roll(depth, -1, axis=axis)
        jump = (a > 0) & (b > 0) & (np.abs(a - b) > 0.01)
        if axis == 0:
            jump[-1, :] = False
        else:
            jump[:, -1] = False
        nb = np.where(jump & ~edge, b, nb)
        edge |= jump
    pick = edge & (rng.random(depth.shape) < fraction)
    mix = rng.random(int(pick.sum()))
    depth[pick] = depth[pick] + mix * (nb[pick] - depth[pick])


def sensor_depth(
    depth_m: ArrayLike,
    rng: np.random.Generator,
    noise_m: float = 0.0015,
    outliers: Artifacts | None = None,
) -> F64:
    """One noisy frame of an exact depth image (``render_depth``): what the sensor reports.

    Flying pixels, then Gaussian noise along the ray, outliers and dropouts (module docstring);
    each call draws fresh noise, so calls on one exact depth give a burst of a static scene.

    Args:
        depth_m: (H, W) exact depth, 0 where nothing is hit; not modified.
        rng: the only source of randomness.
        noise_m: depth noise sigma at 1 m; it scales with depth.
        outliers: sensor artefacts; ``Artifacts()`` when None, ``Artifacts(0, 0, 0)`` for none.

    Returns:
        (H, W) float64 depth, 0 where invalid.
    """
    art = outliers if outliers is not None else Artifacts()
    depth = np.array(depth_m, dtype=np.float64)
    _add_flying(depth, art.flying, rng)
    valid = depth > 0
    depth = np.where(valid, depth + rng.normal(0.0, 1.0, depth.shape) * noise_m * depth, 0.0)
    n_out = round(art.outliers * depth.size)
    if n_out:
        flat = depth.reshape(-1)
        cand = np.flatnonzero(flat > 0)
        pick = cand[rng.integers(0, cand.size, n_out)] if cand.size else cand
        near = np.maximum(0.3, 0.3 * flat[pick])
        flat[pick] = near + rng.random(pick.size) * (flat[pick] - near)
    if art.dropout > 0:
        depth[rng.random(depth.shape) < art.dropout] = 0.0
    return depth


def cloud_from_depth(depth_m: ArrayLike, intrinsics: Intrinsics) -> NDArray[np.float32]:
    """(H, W, 3) float32 camera-frame points of a depth image, 0 where the depth is 0."""
    depth = np.asarray(depth_m, dtype=np.float64)
    return (_rays(intrinsics) * depth[..., None]).astype(np.float32)


def render_cloud(
    heights_m: ArrayLike,
    x_m: ArrayLike,
    y_m: ArrayLike,
    T_board_camera: ArrayLike,
    intrinsics: Intrinsics,
    rng: np.random.Generator,
    noise_m: float = 0.0015,
    outliers: Artifacts | None = None,
    clutter: Sequence[Box] = DEFAULT_CLUTTER,
) -> NDArray[np.float32]:
    """Render an organised camera-frame point cloud of the board, the dough and the clutter.

    ``render_depth``, then ``sensor_depth``, then ``cloud_from_depth``.

    Args:
        heights_m: (ny, nx) dough heights above the board, row = y and column = x.
        x_m: (nx,) evenly spaced cell-centre x coordinates, board frame.
        y_m: (ny,) cell-centre y coordinates, the same spacing.
        T_board_camera: the camera pose in the board frame (ground truth).
        intrinsics: the depth camera (a lens distortion bends every pixel's ray).
        rng: the only source of randomness (same seed, same cloud).
        noise_m: depth noise sigma at 1 m; it scales with depth.
        outliers: sensor artefacts; ``Artifacts()`` when None, ``Artifacts(0, 0, 0)`` for none.
        clutter: boxes in the board frame (``()`` for an empty table).

    Returns:
        (H, W, 3) float32 points in the camera frame (OpenCV: x right, y down, z forward),
        metres; invalid pixels are (0, 0, 0).
    """
    depth = render_depth(heights_m, x_m, y_m, T_board_camera, intrinsics, clutter=clutter)
    return cloud_from_depth(sensor_depth(depth, rng, noise_m, outliers), intrinsics)


def board_plane_in(T_board_camera_used: ArrayLike, T_board_camera_true: ArrayLike) -> F64:
    """The true board plane (z = 0 of the true board frame) in the frame an estimate defines.

    Args:
        T_board_camera_used: the (possibly wrong) extrinsics given to the segmentation.
        T_board_camera_true: the pose the cloud was rendered with.

    Returns:
        ``(nx, ny, nz, offset_m)`` with ``n . p + offset = 0`` and ``nz > 0``.
    """
    T_used_true = np.asarray(T_board_camera_used, float) @ invert(T_board_camera_true)
    n = T_used_true[:3, :3] @ np.array([0.0, 0.0, 1.0])
    offset = -float(n @ T_used_true[:3, 3])
    return np.array([*n, offset])
