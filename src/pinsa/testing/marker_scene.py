"""Synthetic IR images of the board and both ArUco markers, and camera poses that see them.

For tests, benchmarks and examples that need a calibration image without MuJoCo: an ideal
pinhole camera over a planar scene (table, board, the two markers as printed), so the pose an
image was rendered from is known exactly and ``pinsa.perception.markers.calibrate`` can be
checked against it.

Example:
    >>> import numpy as np
    >>> from pinsa.config import StationConfig
    >>> from pinsa.perception.markers import calibrate
    >>> cfg = StationConfig()
    >>> cam = cfg.camera
    >>> K = Intrinsics(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
    >>> T = random_camera_pose(np.random.default_rng(0), K, cfg.markers, cfg.board)
    >>> img = render_marker_scene(T, K, cfg.markers, cfg.board)
    >>> calibrate(img, K, cfg.markers, cfg.board).markers_seen
    (0, 1)
"""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.errors import InputError
from pinsa.geometry import apply, check_transform, invert, look_at, make_transform, rot_z
from pinsa.station.aruco import marker_image
from pinsa.station.layout import (
    BoardConfig,
    MarkersConfig,
    T_world_board_from_config,
    marker_local_corners,
    marker_transform,
)
from pinsa.types import Intrinsics

F64 = NDArray[np.float64]

#: IR intensities of the synthetic scene: table, board, marker white and black.
_TABLE, _BOARD = 70.0, 140.0


def render_marker_scene(
    T_world_camera: ArrayLike,
    intrinsics: Intrinsics,
    markers: MarkersConfig,
    board: BoardConfig,
    *,
    rng: np.random.Generator | None = None,
    blur_sigma_px: float = 0.0,
    noise_std: float = 0.0,
    hidden: Collection[int] = (),
    marker_px: int = 240,
    supersample: int = 4,
) -> NDArray[np.uint8]:
    """Render an ideal pinhole IR image of the board and both markers from a known camera pose.

    A plain planar scene: dark table (world z = 0), a grey board rectangle, and each marker's
    ``marker_image`` (quiet zone included) mapped onto its plane by the exact homography of the
    pinhole camera. Rendering at ``supersample`` times the resolution and area-averaging down
    models the pixel's integration, so edges are anti-aliased as in a real camera. Optional
    Gaussian blur (defocus) and Gaussian pixel noise come last. Assumes all scene corners lie in
    front of the camera and no lens distortion.

    Args:
        T_world_camera: the camera pose to render from.
        intrinsics: image size and pinhole intrinsics.
        markers: marker dictionary, ids, sizes and poses.
        board: board size and layout.
        rng: random generator for the pixel noise; required when ``noise_std > 0``.
        blur_sigma_px: Gaussian blur sigma in output pixels (0 = none).
        noise_std: standard deviation of additive pixel noise, grey levels.
        hidden: marker ids not to draw (to simulate occlusion).
        marker_px: resolution of the marker texture (black square side).
        supersample: render at this factor and downsample (1 = no anti-aliasing).

    Returns:
        (H, W) uint8 image.

    Raises:
        InputError: the camera pose is not rigid, a scene corner is behind the camera, or noise
            is asked for without ``rng``.
    """
    T_wc = check_transform(T_world_camera, "render_marker_scene: T_world_camera")
    if noise_std > 0 and rng is None:
        raise InputError("render_marker_scene: noise_std > 0 needs an rng (numpy Generator)")
    s = int(supersample)
    W, H = intrinsics.width * s, intrinsics.height * s
    # Pixel centres at integers at both resolutions: high-res x_hi = s * (x + 0.5) - 0.5.
    K = np.array(
        [
            [intrinsics.fx * s, 0.0, s * (intrinsics.cx + 0.5) - 0.5],
            [0.0, intrinsics.fy * s, s * (intrinsics.cy + 0.5) - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )
    T_cw = invert(T_wc)
    T_world_board = T_world_board_from_config(board)

    def plane_h(T_world_plane: F64) -> F64:
        """Homography from plane-local (x, y, 1) to high-res pixels."""
        T = T_cw @ T_world_plane
        return K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])

    def project(T_world_plane: F64, xy: F64) -> F64:
        pts = apply(T_cw @ T_world_plane, np.column_stack([xy, np.zeros(len(xy))]))
        if np.any(pts[:, 2] <= 1e-3):
            raise InputError("render_marker_scene: part of the scene lies behind the camera")
        uv = pts @ K.T
        return uv[:, :2] / uv[:, 2:3]

    img: NDArray[Any] = np.full((H, W), _TABLE, dtype=np.float32)
    bx, by = board.size_m[0] / 2, board.size_m[1] / 2
    rect = np.array([[-bx, -by], [bx, -by], [bx, by], [-bx, by]])
    poly = project(T_world_board, rect)
    shift = 4
    cv2.fillConvexPoly(
        img, np.round(poly * (1 << shift)).astype(np.int32), _BOARD, cv2.LINE_8, shift
    )

    for m, T_parent in ((markers.board, T_world_board), (markers.base, np.eye(4))):
        if m.id in hidden:
            continue
        tex = marker_image(markers.dictionary, m.id, marker_px).astype(np.float32)
        n = tex.shape[0]
        k = m.size_m / marker_px  # metres per texture pixel
        # Texture pixel (u, v) -> marker-local (x, y): u right along +x, v down along -y.
        A = np.array([[k, 0.0, k * (0.5 - n / 2)], [0.0, -k, -k * (0.5 - n / 2)], [0.0, 0.0, 1.0]])
        T_world_marker = T_parent @ marker_transform(m)
        half = k * n / 2
        quad = project(
            T_world_marker, np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        )
        # Warp only into the marker's bounding box: the full high-res frame is 16x larger.
        x0, y0 = np.maximum(np.floor(quad.min(axis=0)).astype(int) - 2, 0)
        x1, y1 = np.minimum(np.ceil(quad.max(axis=0)).astype(int) + 3, [W, H])
        if x1 <= x0 or y1 <= y0:
            continue
        shift_roi = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        Hm = shift_roi @ plane_h(T_world_marker) @ A
        size = (int(x1 - x0), int(y1 - y0))
        warped = cv2.warpPerspective(tex, Hm, size, flags=cv2.INTER_LINEAR, borderValue=0.0)
        mask = cv2.warpPerspective(np.ones_like(tex), Hm, size, flags=cv2.INTER_LINEAR)
        roi = img[y0:y1, x0:x1]
        img[y0:y1, x0:x1] = roi * (1.0 - mask) + warped * mask

    # Real IR: the black ink is not 0 and the white paper saturates below 255.
    img = 20.0 + img * (230.0 - 20.0) / 255.0
    if s > 1:
        img = cv2.resize(img, (intrinsics.width, intrinsics.height), interpolation=cv2.INTER_AREA)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    if noise_std > 0 and rng is not None:
        img = img + rng.normal(0.0, noise_std, img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def random_camera_pose(
    rng: np.random.Generator,
    intrinsics: Intrinsics,
    markers: MarkersConfig,
    board: BoardConfig,
    *,
    distance_m: tuple[float, float] = (0.8, 1.2),
    elevation_deg: tuple[float, float] = (40.0, 70.0),
    azimuth_deg: tuple[float, float] = (-35.0, 35.0),
    roll_deg: tuple[float, float] = (-10.0, 10.0),
    margin_px: float = 15.0,
    max_tries: int = 1000,
) -> F64:
    """A random oblique camera pose ``T_world_camera`` that sees both markers whole.

    The camera looks at a point near the midpoint of the two marker centres (3 cm jitter), from
    ``distance_m`` away, ``elevation_deg`` above the table and ``azimuth_deg`` about world z from
    world +x (the side opposite the robot, as in the paper's station), then rolls about its
    optical axis by ``roll_deg``. Poses whose image would cut a marker's quiet zone (closer than
    ``margin_px`` to the image border) are drawn again.

    Args:
        rng: the random generator (the only source of randomness).
        intrinsics: image size and pinhole intrinsics.
        markers: the two markers' sizes and poses.
        board: the station layout.
        distance_m: (min, max) distance from the look-at point.
        elevation_deg: (min, max) elevation of the viewing direction above the table.
        azimuth_deg: (min, max) azimuth of the camera position about world z, from world +x.
        roll_deg: (min, max) roll about the optical axis.
        margin_px: how far inside the image the markers (quiet zones included) must lie.
        max_tries: draws before giving up.

    Raises:
        InputError: no draw within ``max_tries`` sees both markers (ranges too wide for the lens).
    """
    T_world_board = T_world_board_from_config(board)
    parents = ((markers.board, T_world_board), (markers.base, np.eye(4)))
    # The quiet zone (one cell) widens each marker by 2/6 for 4x4 markers; 1.5x covers any.
    outline = np.vstack(
        [apply(T @ marker_transform(m), marker_local_corners(1.5 * m.size_m)) for m, T in parents]
    )
    mid = np.mean([apply(T, np.asarray(m.center_m)) for m, T in parents], axis=0)
    for _ in range(max_tries):
        target = mid + np.array([*rng.normal(0.0, 0.03, 2), 0.0])
        dist = rng.uniform(*distance_m)
        el, az = np.radians(rng.uniform(*elevation_deg)), np.radians(rng.uniform(*azimuth_deg))
        roll = np.radians(rng.uniform(*roll_deg))
        eye = target + dist * np.array(
            [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
        )
        T = look_at(eye, target) @ make_transform(rot_z(roll), np.zeros(3))
        p = apply(invert(T), outline)
        if np.any(p[:, 2] <= 0.05):
            continue
        uv = p[:, :2] / p[:, 2:3] * [intrinsics.fx, intrinsics.fy] + [intrinsics.cx, intrinsics.cy]
        lo = margin_px
        hi = np.array([intrinsics.width, intrinsics.height]) - 1 - margin_px
        if np.all(uv >= lo) and np.all(uv <= hi):
            return T
    raise InputError(
        f"random_camera_pose: no pose in {max_tries} draws sees both markers; "
        "narrow the distance/elevation/azimuth ranges"
    )
