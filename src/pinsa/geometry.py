"""Rigid transforms as 4x4 arrays named ``T_<to>_<from>``, and small helpers on them."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.errors import InputError

Array = NDArray[np.float64]


def make_transform(R: ArrayLike, t: ArrayLike) -> Array:
    """Build a 4x4 transform from a 3x3 rotation and a translation.

    Example:
        >>> make_transform(np.eye(3), [1.0, 2.0, 3.0])[:3, 3]
        array([1., 2., 3.])
    """
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=float)
    T[:3, 3] = np.asarray(t, dtype=float)
    return T


def invert(T: ArrayLike) -> Array:
    """Invert a rigid transform (``T_a_b`` -> ``T_b_a``) without a general matrix inverse."""
    T = np.asarray(T, dtype=float)
    R = T[:3, :3]
    return make_transform(R.T, -R.T @ T[:3, 3])


def apply(T: ArrayLike, points: ArrayLike) -> Array:
    """Map (..., 3) points through ``T`` (``apply(T_board_camera, p_camera) -> p_board``)."""
    T = np.asarray(T, dtype=float)
    p = np.asarray(points, dtype=float)
    return p @ T[:3, :3].T + T[:3, 3]


def rot_z(angle_rad: float) -> Array:
    """Rotation about z by ``angle_rad``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle_rad: float) -> Array:
    """Rotation about x by ``angle_rad``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> Array:
    """Rotation about y by ``angle_rad``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> Array:
    """Pose ``T_parent_camera`` of an OpenCV camera (x right, y down, z forward) at ``eye``.

    Args:
        eye: camera position in the parent frame, metres.
        target: the point the optical axis goes through.
        up: the parent-frame direction that appears up in the image.

    Returns:
        The 4x4 transform from the camera frame to the parent frame.
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise InputError("look_at: the view direction is parallel to 'up'; choose another up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), eye)


def rotation_angle_deg(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Angle of the rotation taking ``R_b`` to ``R_a``, in degrees."""
    R = np.asarray(R_a, dtype=float)[:3, :3] @ np.asarray(R_b, dtype=float)[:3, :3].T
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


def _non_number(value: Any) -> str:
    """The first entry of a nested list/tuple/array that is not a real number, described; or ''.

    ``np.asarray(..., dtype=float)`` would turn ``"1.0"`` and ``True`` into numbers: a matrix
    written with strings or booleans is malformed, not a transform.
    """
    if isinstance(value, np.ndarray):
        return "" if value.dtype.kind in "fiu" else _non_number(value.tolist())
    if isinstance(value, list | tuple):
        return next((d for d in map(_non_number, value) if d), "")
    number = isinstance(value, int | float | np.integer | np.floating)
    if not number or isinstance(value, bool | np.bool_):
        return f"{type(value).__name__} {value!r:.40}"
    return ""


def check_transform(T: ArrayLike, name: str, tol: float = 1e-3) -> Array:
    """Validate a 4x4 rigid transform and return it as float64.

    Raises:
        InputError: entries that are not numbers (strings, booleans, null), wrong shape,
            non-finite values, a rotation that is not orthonormal with det +1, or a last row
            other than [0, 0, 0, 1].
    """
    bad = _non_number(T) if isinstance(T, list | tuple | np.ndarray) else ""
    if bad:
        raise InputError(f"{name}: every entry of the 4x4 matrix must be a number, got {bad}")
    try:
        T = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: not a numeric 4x4 matrix ({exc})") from None
    if T.shape != (4, 4):
        raise InputError(f"{name}: expected a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError(f"{name}: contains NaN or infinite values")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol):
        raise InputError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=tol) or np.linalg.det(R) < 0:
        raise InputError(f"{name}: the 3x3 block is not a rotation (orthonormal, det +1)")
    return T


def principal_axis(xy: ArrayLike) -> tuple[tuple[float, float], tuple[float, float]]:
    """Mean and major principal axis of 2-D points (PCA): the dough's spine.

    The one spine function: the measured cloud's (``pinsa.perception.measure``) and the dough
    model's footprint (``pinsa.dough.heightfield``) both come here. The axis sign is fixed so
    that ``ux > 0``, or ``uy > 0`` when ``ux == 0``: it points toward board +x and its yaw lies
    in (-90°, 90°].

    Returns:
        ``((cx, cy), (ux, uy))`` with a unit axis.

    Example:
        >>> centre, axis = principal_axis([[0.0, 0.0], [2.0, 1.0], [4.0, 2.0]])
        >>> centre, [round(v, 6) for v in axis]  # along (2, 1) / sqrt(5)
        ((2.0, 1.0), [0.894427, 0.447214])
    """
    pts = np.asarray(xy, dtype=np.float64)
    mean = pts.mean(axis=0)
    return principal_axis_about((float(mean[0]), float(mean[1])), pts - mean)


def principal_axis_about(
    mean_xy: tuple[float, float], offsets: NDArray[np.float64]
) -> tuple[tuple[float, float], tuple[float, float]]:
    """``principal_axis`` of points given as their mean and their (K, 2) offsets from it.

    For a caller that has both at hand (``pinsa.perception.measure``'s compiled footprint);
    the axis comes out as ``principal_axis`` makes it, sign convention and all.
    """
    d = np.asarray(offsets, dtype=np.float64)
    _, vecs = np.linalg.eigh(d.T @ d)
    ux, uy = vecs[:, 1]  # eigenvector of the largest eigenvalue
    if ux < -1e-12 or (abs(ux) <= 1e-12 and uy < 0):
        ux, uy = -ux, -uy
    norm = float(np.hypot(ux, uy))
    return (float(mean_xy[0]), float(mean_xy[1])), (float(ux / norm), float(uy / norm))
