"""Which pixels of the fixed camera can see the ROI box: computed once per calibration.

The camera is fixed to the board between calibrations, so the pixels whose ray passes through
the board-frame ROI box (``[perception] roi_m``) are known before any frame arrives: a point of
a pixel lies on that pixel's ray (``pinsa.station.lens.pixel_rays``, lens distortion included),
so a pixel whose ray misses the box can never give a point inside it, whatever its depth. The
perception transforms, crops and fits only these pixels (``segment_dough(..., pixels=...)``);
on a frame that shows the whole table the ROI is a sixth of the image or less.

::

    intrinsics + distortion --pixel_rays--> rays --T_board_camera--> board-frame rays
      --slab test against roi_m grown by ROI_PIXEL_MARGIN_M--> RoiPixels (sorted flat indices)

The box is grown by ``ROI_PIXEL_MARGIN_M`` so that a point rounded to float32, or back-projected
by a driver whose undistortion differs from OpenCV's by a fraction of a pixel, still falls
among the chosen pixels: the crop after it is exact, so the chosen set only has to contain
every pixel that can reach the box, and then the result is that of cropping the whole frame.

Example:
    >>> from pinsa.config import PerceptionConfig
    >>> from pinsa.testing.clouds import default_view
    >>> T, K = default_view()
    >>> view = roi_box_pixels(K, T, PerceptionConfig().roi_m)
    >>> 0.1 < view.index.size / (K.width * K.height) < 0.25
    True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pinsa.errors import InputError
from pinsa.geometry import check_transform
from pinsa.station.lens import pixel_rays
from pinsa.types import Intrinsics

#: The ROI box is grown by this much on every side before the pixels that see it are chosen
#: (about 5 px at 1 m): a safety margin, not a change of the crop (the crop stays exact).
ROI_PIXEL_MARGIN_M = 0.01


@dataclass(frozen=True, eq=False)
class RoiPixels:
    """The pixels of one camera pose that can see the ROI box.

    Attributes:
        index: sorted flat indices (row-major, ``v * width + u``) of the pixels whose ray passes
            through the grown ROI box; read-only.
        rays: (K, 3) float32 camera-frame rays of those pixels (z = 1), read-only: a fused depth
            ``d`` is back-projected as ``rays * d[:, None]``, as ``lens.cloud_from_depth`` does.
        shape: the image's (height, width).
    """

    index: NDArray[np.intp]
    rays: NDArray[np.float32]
    shape: tuple[int, int]

    @property
    def fraction(self) -> float:
        """The fraction of the image's pixels chosen."""
        return float(self.index.size) / float(self.shape[0] * self.shape[1])


def _slab_hits(
    origin: NDArray[np.float64], dirs: NDArray[np.float64], box: tuple[float, ...]
) -> NDArray[np.bool_]:
    """Rays ``origin + s * dirs`` (s > 0) that pass through the axis-aligned box."""
    s_near = np.zeros(dirs.shape[0])
    s_far = np.full(dirs.shape[0], np.inf)
    for k in range(3):
        lo, hi = box[2 * k], box[2 * k + 1]
        d = dirs[:, k]
        parallel = np.abs(d) < 1e-12
        with np.errstate(divide="ignore", invalid="ignore"):
            s1 = (lo - origin[k]) / d
            s2 = (hi - origin[k]) / d
        inside = lo <= origin[k] <= hi
        # A ray parallel to the slab is inside it everywhere or nowhere.
        near = np.where(parallel, 0.0 if inside else np.inf, np.minimum(s1, s2))
        far = np.where(parallel, np.inf if inside else -np.inf, np.maximum(s1, s2))
        s_near = np.maximum(s_near, near)
        s_far = np.minimum(s_far, far)
    return (s_near <= s_far) & (s_far > 0.0)


def roi_box_pixels(
    intrinsics: Intrinsics,
    T_board_camera: NDArray[np.float64],
    roi_m: tuple[float, ...],
    margin_m: float = ROI_PIXEL_MARGIN_M,
) -> RoiPixels:
    """The pixels whose ray passes through the ROI box grown by ``margin_m``.

    Args:
        intrinsics: the depth camera, lens distortion included.
        T_board_camera: camera-to-board transform (the calibration).
        roi_m: the board-frame box (xmin, xmax, ymin, ymax, zmin, zmax).
        margin_m: how much the box is grown on every side (>= 0).

    Returns:
        The chosen pixels (see ``RoiPixels``).

    Raises:
        InputError: a bad transform, ROI or margin.
    """
    T = check_transform(T_board_camera, "roi_box_pixels: T_board_camera")
    if len(roi_m) != 6 or not np.all(np.isfinite(roi_m)):
        raise InputError(f"roi_box_pixels: roi_m must be 6 finite numbers, got {roi_m}")
    if not (np.isfinite(margin_m) and margin_m >= 0.0):
        raise InputError(f"roi_box_pixels: margin_m must be >= 0, got {margin_m}")
    grown = tuple(float(v) + (margin_m if k % 2 else -margin_m) for k, v in enumerate(roi_m))
    rays = pixel_rays(intrinsics).reshape(-1, 3)
    hit = _slab_hits(T[:3, 3], rays.astype(np.float64) @ T[:3, :3].T, grown)
    index = np.flatnonzero(hit)
    chosen = np.ascontiguousarray(rays[index])
    index.setflags(write=False)
    chosen.setflags(write=False)
    return RoiPixels(index=index, rays=chosen, shape=(intrinsics.height, intrinsics.width))
