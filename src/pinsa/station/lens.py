"""Pixels to rays through a real lens, and a depth image to a camera-frame cloud.

A depth camera's depth is the distance along its optical axis, so a pixel's point is its ray
``(x, y, 1)`` times the depth. On an ideal pinhole the ray is ``((u - cx) / fx, (v - cy) / fy)``;
the Azure Kinect's depth lens is wide and strongly distorted (OpenCV's rational model), and the
pinhole ray is off by tens of millimetres at the edges of the image. ``pixel_rays`` undistorts
every pixel once per set of intrinsics (``cv2.undistortPoints``, iterated to convergence) and
keeps the table, so a frame costs one multiply.

Example:
    >>> import numpy as np
    >>> from pinsa.types import Intrinsics
    >>> k = Intrinsics(4, 3, 2.0, 2.0, 1.5, 1.0)
    >>> pixel_rays(k)[1, 3].tolist()
    [0.75, 0.0, 1.0]
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.errors import InputError
from pinsa.types import Intrinsics

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]


def _camera_matrix(k: Intrinsics) -> F64:
    return np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])


def _check(k: Intrinsics) -> None:
    if len(k.distortion) not in (0, 4, 5, 8, 12, 14):
        raise InputError(
            f"lens distortion has {len(k.distortion)} coefficients; OpenCV takes 4, 5, 8, 12 "
            "or 14 (the Azure Kinect's rational model: k1 k2 p1 p2 k3 k4 k5 k6)"
        )


def undistort_pixels(k: Intrinsics, uv: ArrayLike) -> F64:
    """Normalised ideal image coordinates ``(x, y)`` (ray = ``(x, y, 1)``) of (N, 2) pixels."""
    _check(k)
    pts = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if not k.distorted:
        return np.column_stack([(pts[:, 0] - k.cx) / k.fx, (pts[:, 1] - k.cy) / k.fy])
    import cv2

    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    out = cv2.undistortPoints(
        pts.reshape(-1, 1, 2),
        _camera_matrix(k),
        np.asarray(k.distortion, dtype=np.float64),
        None,
        None,
        None,
        criteria,
    )
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def undistorted_pixels(k: Intrinsics, uv: ArrayLike) -> F64:
    """Where (N, 2) pixels would fall on the ideal pinhole camera with the same fx fy cx cy.

    A detector works on the distorted image; a pinhole pose solver wants these.
    """
    xy = undistort_pixels(k, uv)
    return np.column_stack([xy[:, 0] * k.fx + k.cx, xy[:, 1] * k.fy + k.cy])


def project(k: Intrinsics, points_m: ArrayLike) -> F64:
    """Pixel positions of (N, 3) camera-frame points through the lens (z > 0 assumed)."""
    _check(k)
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if not k.distorted:
        return np.column_stack([k.fx * p[:, 0] / p[:, 2] + k.cx, k.fy * p[:, 1] / p[:, 2] + k.cy])
    import cv2

    uv, _ = cv2.projectPoints(
        p, np.zeros(3), np.zeros(3), _camera_matrix(k), np.asarray(k.distortion, dtype=np.float64)
    )
    return np.asarray(uv, dtype=np.float64).reshape(-1, 2)


@functools.lru_cache(maxsize=8)
def _ray_table(k: Intrinsics) -> F32:
    u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
    xy = undistort_pixels(k, np.column_stack([u.ravel(), v.ravel()]))
    rays = np.empty((k.height, k.width, 3), dtype=np.float32)
    rays[..., 0] = xy[:, 0].reshape(k.height, k.width)
    rays[..., 1] = xy[:, 1].reshape(k.height, k.width)
    rays[..., 2] = 1.0
    rays.setflags(write=False)
    return rays


def pixel_rays(k: Intrinsics) -> F32:
    """(H, W, 3) float32 ray of every pixel with z = 1 (read-only, cached per intrinsics)."""
    _check(k)
    return _ray_table(k)


def cloud_from_depth(depth_m: ArrayLike, k: Intrinsics) -> F32:
    """(H, W, 3) float32 camera-frame points, metres, 0 where the depth is 0 (invalid).

    Raises:
        InputError: the depth image's shape is not the intrinsics' (H, W).
    """
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.shape != (k.height, k.width):
        raise InputError(
            f"depth image is {depth.shape} but the intrinsics are for ({k.height}, {k.width})"
        )
    return pixel_rays(k) * depth[..., None]
