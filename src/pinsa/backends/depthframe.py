"""Sensor depth and IR to a ``Frame``: what the Kinect camera and the replay camera share.

A depth sensor reports integer millimetres (0 where it saw nothing) and a 16-bit IR image; the
station works in float32 metres and a uint8 image the marker detector reads. Both hardware
cameras go through these few functions, so the units, the fusion of several frames and the
back-projection through the lens (``pinsa.station.lens``) are written once.

Example:
    >>> import numpy as np
    >>> stack = np.array([[[1000, 0]], [[1002, 0]], [[0, 900]]], dtype=np.uint16)
    >>> fuse_depth_mm(stack).tolist()
    [[1.0010000467300415, 0.0]]
    >>> ir_to_uint8(np.array([[0, 100, 400, 65535]], dtype=np.uint16), 50.0).tolist()
    [[0, 64, 255, 255]]
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.station.lens import cloud_from_depth
from pinsa.types import Frame, Intrinsics

F32 = NDArray[np.float32]
U16 = NDArray[np.uint16]

#: The largest depth a uint16 millimetre image holds.
MAX_DEPTH_MM = int(np.iinfo(np.uint16).max)


def depth_m_from_mm(depth_mm: ArrayLike) -> F32:
    """Integer millimetres (0 invalid) to float32 metres (0 invalid)."""
    return np.asarray(depth_mm, dtype=np.float32) / np.float32(1000.0)


def depth_mm_from_m(depth_m: ArrayLike) -> U16:
    """Float metres to the sensor's uint16 millimetres: rounded; 0, negative or non-finite -> 0.

    Depths beyond ``MAX_DEPTH_MM`` (65.5 m, beyond any depth camera) are stored as invalid.
    """
    mm = np.rint(np.asarray(depth_m, dtype=np.float64) * 1000.0)
    ok = np.isfinite(mm) & (mm > 0) & (mm <= MAX_DEPTH_MM)
    return np.where(ok, mm, 0.0).astype(np.uint16)


def fuse_depth_mm(stack_mm: ArrayLike) -> F32:
    """Fuse (N, H, W) millimetre depth frames into one (H, W) float32 depth in metres.

    Each pixel is the mean of its valid (non-zero) samples; a pixel valid in fewer than half of
    the frames is invalid (0): one stray return must not make a pixel that mostly saw nothing.

    Args:
        stack_mm: N >= 1 depth frames of the same shape, integer millimetres, 0 invalid.

    Returns:
        (H, W) float32 depth, metres, 0 where invalid.

    Raises:
        ValueError: not a non-empty (N, H, W) stack.
    """
    stack = np.asarray(stack_mm)
    if stack.ndim != 3 or stack.shape[0] == 0:
        raise ValueError(f"expected (N, H, W) depth frames with N >= 1, got {stack.shape}")
    if stack.shape[0] == 1:  # the frame itself: 0 stays 0 (a third of the time of the general case)
        return stack[0].astype(np.float32) / np.float32(1000.0)
    valid = stack > 0
    count = valid.sum(axis=0)
    total = stack.sum(axis=0, dtype=np.float64)
    keep = 2 * count >= stack.shape[0]
    mean_mm = np.where(keep, total / np.maximum(count, 1), 0.0)
    return (mean_mm / 1000.0).astype(np.float32)


def ir_to_uint8(ir: ArrayLike, clip_percentile: float) -> NDArray[np.uint8]:
    """Scale a 16-bit IR image to uint8 for the marker detector.

    The IR saturates at 65535 where it reflects straight back (a glossy tile, a screw head);
    scaling by the maximum would crush everything else to a few grey levels. The image is
    clipped at ``clip_percentile`` of its valid (non-zero) pixels and that level becomes 255.

    Args:
        ir: (H, W) IR image, any non-negative numbers (several frames' mean included).
        clip_percentile: in (0, 100]; 100 scales by the brightest valid pixel.

    Returns:
        (H, W) uint8 image; 0 where the IR is 0; all 0 when no pixel is lit.
    """
    img = np.asarray(ir, dtype=np.float32)
    values = img[img > 0]
    if values.size == 0:
        return np.zeros(img.shape, dtype=np.uint8)
    # np.percentile's linear interpolation, from a partial sort (a sixth of the time of a sort)
    rank = (values.size - 1) * clip_percentile / 100.0
    lo, hi = math.floor(rank), math.ceil(rank)
    part = np.partition(values, [lo, hi])
    top = float(part[lo]) + (float(part[hi]) - float(part[lo])) * (rank - lo)
    scaled = np.clip(img * np.float32(255.0 / top), 0.0, 255.0)
    return np.rint(scaled).astype(np.uint8)


def frame_from_depth(
    depth_m: ArrayLike, image: NDArray[np.uint8], intrinsics: Intrinsics, timestamp_s: float
) -> Frame:
    """A ``Frame``: the depth, its cloud back-projected through the lens, the image.

    Raises:
        InputError: the depth image does not have the intrinsics' shape.
    """
    depth = np.asarray(depth_m, dtype=np.float32)
    return Frame(
        depth_m=depth,
        points_m=cloud_from_depth(depth, intrinsics),
        image=image,
        intrinsics=intrinsics,
        timestamp_s=float(timestamp_s),
    )
