"""The ``pinsa segment`` job: read a cloud and extrinsics, segment the dough, report its state.

Example:
    >>> import tempfile, pathlib
    >>> from pinsa.perception.io import write_extrinsics, write_ply
    >>> from pinsa.perception.synthetic import default_view, dome_heights, render_cloud
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> T, K = default_view()
    >>> x = y = np.linspace(-0.1, 0.1, 101)
    >>> write_ply(d / "c.ply", render_cloud(dome_heights(x, y), x, y, T, K,
    ...                                     np.random.default_rng(0)))
    >>> write_extrinsics(d / "T.json", T)
    >>> report = run_segment(SegmentJob(d / "c.ply", d / "T.json"))
    >>> round(report["height_m"], 2)
    0.05
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pinsa.config import PerceptionConfig
from pinsa.errors import InputError, PinsaError
from pinsa.perception.io import read_cloud, read_extrinsics
from pinsa.perception.measure import measure
from pinsa.perception.segment import segment_dough


@dataclass(frozen=True)
class SegmentJob:
    """What ``pinsa segment`` is asked to do.

    Attributes:
        cloud_path: camera-frame cloud, ``.ply`` or ``.npy``.
        extrinsics_path: JSON ``{"T_board_camera": 4x4}``.
        roi_m: board-frame ROI (xmin, xmax, ymin, ymax, zmin, zmax); None keeps the default.
        seed: RANSAC seed.
        perception: the other segmentation settings.
    """

    cloud_path: str | Path
    extrinsics_path: str | Path
    roi_m: tuple[float, ...] | None = None
    seed: int = 0
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)


def _config(job: SegmentJob) -> PerceptionConfig:
    if job.roi_m is None:
        return job.perception
    if len(job.roi_m) != 6:
        raise InputError(f"--roi: expected 6 values XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX, got {job.roi_m}")
    roi = tuple(float(v) for v in job.roi_m)
    if not all(np.isfinite(roi)):
        raise InputError(f"--roi: values must be finite, got {roi}")
    cfg = dataclasses.replace(job.perception, roi_m=roi)  # type: ignore[arg-type]
    try:
        cfg.validate()
    except ValueError as exc:
        raise InputError(f"--roi: {exc}") from None
    return cfg


def run_segment(job: SegmentJob) -> dict[str, Any]:
    """Segment one cloud and measure the dough.

    Returns:
        ``{"height_m", "centroid_m": [x, y], "axis": [ux, uy], "highest_m": [x, y],
        "n_points"}`` in the board frame, plain floats and ints (ready for JSON).

    Raises:
        InputError: a bad file, transform or ROI.
        PerceptionError: no board plane or no dough in the ROI.
    """
    cfg = _config(job)
    T = read_extrinsics(job.extrinsics_path)
    points = read_cloud(job.cloud_path)
    try:
        cloud = segment_dough(points, T, cfg, np.random.default_rng(job.seed))
        state = measure(cloud)
    except PinsaError as exc:
        # the same message, said of the file the user gave
        raise type(exc)(f"{job.cloud_path}: {exc}") from None
    return {
        "height_m": state.height_m,
        "centroid_m": list(state.centroid_xy_m),
        "axis": list(state.axis_xy),
        "highest_m": list(state.highest_xy_m),
        "n_points": state.n_points,
    }
