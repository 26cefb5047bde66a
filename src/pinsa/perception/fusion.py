"""A scan is a burst: fuse N depth frames of a static scene per pixel, before back-projection.

The camera gives 30 frames a second and the dough does not move between presses, so a scan can
take N frames (``[perception] scan_frames``) and fuse them. Per pixel::

    N depths --drop invalid (<= 0, NaN)--> valid samples --median--> m
      --drop samples farther than FUSION_TOL_M from m (flying pixels, outliers)--> inliers
      --fewer than a majority of the N frames left?--> invalid (a pixel that flickers)
      --mean--> fused depth, and std / sqrt(n) --> its standard error

The median keeps one wild sample (a flying pixel mixing the dough's edge with the board behind
it, an outlier in front of the surface) from pulling the mean; the majority rule drops a pixel
that the burst does not agree on at all (it sits on a depth edge and flies in most frames, or
it has dropped out in most). The mean of the inliers then cuts the noise by sqrt(n).

N = 1 is no fusion: the frame as it is (the perception does not call this then).

Example:
    >>> import numpy as np
    >>> burst = np.array([[1.000, 0.0, 0.9], [1.002, 0.0, 0.5], [0.998, 1.0, 0.9]])
    >>> fused = fuse_depths(burst)
    >>> [round(float(d), 3) for d in fused.depth_m], fused.count.tolist()
    ([1.0, 0.0, 0.9], [3, 0, 2])
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.errors import InputError
from pinsa.types import Frame

#: A sample this far from its pixel's median depth over the burst is rejected: some 6 sigma of
#: the depth noise at the station's ~1 m (1.2-1.5 mm), while a flying pixel between the dough
#: and the board behind it is off by up to the depth edge (centimetres).
FUSION_TOL_M = 0.008


@dataclass(frozen=True, eq=False)
class FusedDepth:
    """Per-pixel fusion of a burst (``fuse_depths``).

    Attributes:
        depth_m: fused depth, float32, the shape of one input frame; 0 where invalid.
        se_m: standard error of the fused depth (sample std of the inliers / sqrt(count)),
            float32; NaN where fewer than two samples were kept.
        count: samples kept per pixel (0 where invalid).
        n_frames: frames fused.
    """

    depth_m: NDArray[np.float32]
    se_m: NDArray[np.float32]
    count: NDArray[np.int16]
    n_frames: int


@functools.cache
def _network(n: int) -> tuple[tuple[int, int], ...]:
    """Batcher's odd-even merge sorting network for ``n`` inputs: (low, high) index pairs.

    Built for the next power of two; a comparator with a leg past ``n`` is left out, which is
    right when the missing inputs are +inf (they never move).
    """
    size = 1
    while size < n:
        size *= 2
    pairs = []
    p = 1
    while p < size:
        k = p
        while k >= 1:
            for j in range(k % p, size - k, 2 * k):
                for i in range(min(k, size - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p) and i + j + k < n:
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return tuple(pairs)


def _sorted_rows(z: NDArray[np.float32]) -> list[NDArray[np.float32]]:
    """The rows of (N, K) ``z`` sorted per column, as N arrays.

    A sorting network of elementwise minimum/maximum over whole rows: for the few frames of a
    burst it is several times faster than ``np.sort`` along the first axis.
    """
    rows = [row.copy() for row in z]
    spare = np.empty_like(rows[0])
    for a, b in _network(len(rows)):
        low = np.minimum(rows[a], rows[b], out=spare)
        np.maximum(rows[a], rows[b], out=rows[b])
        spare, rows[a] = rows[a], low
    return rows


def fuse_depths(depths: ArrayLike, tol_m: float = FUSION_TOL_M) -> FusedDepth:
    """Fuse a burst of depth images (or of the same pixels of each) per pixel.

    Args:
        depths: (N, ...) depths of N frames of a static scene, metres; 0, NaN or inf is
            invalid.
        tol_m: inlier distance from the pixel's median (> 0).

    Returns:
        The fused depth, its standard error and the samples kept (``FusedDepth``). A pixel
        needs more than half of the N frames within ``tol_m`` of its median to be valid.

    Raises:
        InputError: no frame, a non-numeric array, or a tolerance that is not positive.
    """
    stack = np.asarray(depths)
    if stack.ndim < 2 or stack.shape[0] < 1 or not np.issubdtype(stack.dtype, np.floating):
        raise InputError(
            f"fuse_depths: need an (N, ...) float array of N >= 1 depth frames, got dtype "
            f"{stack.dtype} and shape {stack.shape}"
        )
    if not (np.isfinite(tol_m) and tol_m > 0.0):
        raise InputError(f"fuse_depths: tol_m must be > 0, got {tol_m}")
    n = stack.shape[0]
    shape = stack.shape[1:]
    z = np.ascontiguousarray(stack.reshape(n, -1), dtype=np.float32)
    with np.errstate(invalid="ignore"):
        valid = (z > 0) & np.isfinite(z)  # 0, NaN and inf are no depth
    n_valid = np.count_nonzero(valid, axis=0)
    # Invalid samples sort last (+inf), so the valid ones of a pixel are its first n_valid.
    ordered = _sorted_rows(np.where(valid, z, np.float32(np.inf)))
    median = _median(ordered, n_valid)
    tol = np.float32(tol_m)
    count = np.zeros(z.shape[1], dtype=np.int16)
    s1 = np.zeros(z.shape[1], dtype=np.float32)
    s2 = np.zeros(z.shape[1], dtype=np.float32)
    # Sums of the deviations from the median, not of the depths: float32 keeps their digits.
    for k in range(n):
        dev = z[k] - median
        ok = valid[k] & (np.abs(dev) <= tol)
        count += ok
        dev = np.where(ok, dev, np.float32(0.0))  # not dev * ok: a NaN sample stays NaN
        s1 += dev
        s2 += dev * dev
    keep = count > n // 2
    safe = np.maximum(count, 1).astype(np.float32)
    mean_dev = s1 / safe
    depth = np.where(keep, median + mean_dev, np.float32(0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.maximum(s2 - safe * mean_dev * mean_dev, 0.0) / (safe - 1.0)
        se = np.where(keep & (count >= 2), np.sqrt(var / safe), np.float32(np.nan))
    return FusedDepth(
        depth_m=depth.astype(np.float32, copy=False).reshape(shape),
        se_m=se.astype(np.float32, copy=False).reshape(shape),
        count=np.where(keep, count, 0).astype(np.int16).reshape(shape),
        n_frames=n,
    )


def _median(ordered: list[NDArray[np.float32]], n_valid: NDArray[np.intp]) -> NDArray[np.float32]:
    """Per pixel, the median of its first ``n_valid`` sorted samples; 0 where there are none."""
    n = len(ordered)
    lo, hi = ordered[(n - 1) // 2], ordered[n // 2]
    median = np.float32(0.5) * (lo + hi)
    # Most pixels are valid in every frame; the others take their own middle samples.
    short = np.flatnonzero(n_valid < n)
    if short.size:
        m = n_valid[short]
        rows = np.stack([r[short] for r in ordered])
        a = np.take_along_axis(rows, (np.maximum(m - 1, 0) // 2)[None], axis=0)[0]
        b = np.take_along_axis(rows, (m // 2)[None], axis=0)[0]
        median[short] = np.where(m > 0, np.float32(0.5) * (a + np.where(m > 1, b, a)), 0.0)
    return median


def check_burst(frames: Sequence[Frame]) -> None:
    """Check the frames of a burst can be fused: at least one, one camera, one image size.

    Raises:
        InputError: no frame, or frames of different sizes or intrinsics.
    """
    if not frames:
        raise InputError("a burst needs at least one frame")
    first = frames[0]
    shape = np.shape(first.depth_m)
    for k, f in enumerate(frames[1:], start=2):
        if np.shape(f.depth_m) != shape or f.intrinsics != first.intrinsics:
            raise InputError(
                f"frame {k} of the burst is {np.shape(f.depth_m)} with {f.intrinsics}, frame 1 "
                f"{shape} with {first.intrinsics}: a burst is one camera's frames"
            )
