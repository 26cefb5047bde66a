"""The ``pinsa segment`` job: read a cloud and extrinsics, segment the dough, report its state.

Example:
    >>> import tempfile, pathlib
    >>> from pinsa.perception.io import write_extrinsics, write_ply
    >>> from pinsa.testing.clouds import default_view, dome_heights, render_cloud
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> T, K = default_view()
    >>> x = y = np.linspace(-0.1, 0.1, 101)
    >>> write_ply(d / "c.ply", render_cloud(dome_heights(x, y), x, y, T, K,
    ...                                     np.random.default_rng(0)))
    >>> write_extrinsics(d / "T.json", T)
    >>> report = run_segment(SegmentJob(d / "c.ply", d / "T.json"))
    >>> round(report["height_m"], 2), report["clipped_by_roi"]
    (0.05, [])
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pinsa.config import PerceptionConfig
from pinsa.errors import InputError, PinsaError
from pinsa.perception.io import read_cloud, read_extrinsics
from pinsa.perception.measure import measure
from pinsa.perception.segment import roi_touched, segment_dough


@dataclass(frozen=True)
class SegmentJob:
    """What ``pinsa segment`` is asked to do.

    Attributes:
        cloud_path: camera-frame cloud, ``.ply`` or ``.npy``.
        extrinsics_path: JSON ``{"T_board_camera": 4x4}``.
        roi_m: board-frame ROI (xmin, xmax, ymin, ymax, zmin, zmax); None keeps the default.
        seed: RANSAC seed.
        perception: the other segmentation settings.
        quiet: no warning on stderr when the dough touches the ROI (the report's
            ``clipped_by_roi`` says it all the same).
    """

    cloud_path: str | Path
    extrinsics_path: str | Path
    roi_m: tuple[float, ...] | None = None
    seed: int = 0
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    quiet: bool = False


def _config(job: SegmentJob) -> PerceptionConfig:
    if job.roi_m is None:
        return job.perception
    if len(job.roi_m) != 6:
        raise InputError(f"--roi: expected 6 values XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX, got {job.roi_m}")
    x0, x1, y0, y1, z0, z1 = (float(v) for v in job.roi_m)
    if not all(np.isfinite((x0, x1, y0, y1, z0, z1))):
        raise InputError(f"--roi: values must be finite, got {(x0, x1, y0, y1, z0, z1)}")
    # the same checks as a station file's roi_m (pinsa.config.roi_problem): finite, ordered,
    # within a few metres of the board, the board plane inside and the top above it
    cfg = dataclasses.replace(job.perception, roi_m=(x0, x1, y0, y1, z0, z1))
    try:
        cfg.validate()
    except ValueError as exc:
        raise InputError(f"--roi: {exc}") from None
    return cfg


def _clipping_warning(path: str | Path, faces: tuple[str, ...], roi: tuple[float, ...]) -> str:
    x0, x1, y0, y1, _, z1 = roi
    at = {"x_min": x0, "x_max": x1, "y_min": y0, "y_max": y1, "top": z1}
    named = ", ".join(f"{f} ({at[f]:+.3f} m)" for f in faces)
    short = [w for w, hit in (("height", "top" in faces), ("footprint", faces != ("top",))) if hit]
    return (
        f"pinsa: warning: {path}: the dough touches the ROI at {named}: the crop may cut it, so "
        f"its {' and '.join(short)} may be short; widen --roi"
    )


def run_segment(job: SegmentJob) -> dict[str, Any]:
    """Segment one cloud and measure the dough.

    When the dough touches a side or the top of the ROI (``pinsa.perception.segment.
    roi_touched``, the test the loop uses for the sides), the crop may have cut it: the report
    names those faces in ``clipped_by_roi`` and, unless ``job.quiet``, a warning says so on
    stderr.

    Returns:
        ``{"height_m", "height_se_m", "centroid_m": [x, y], "axis": [ux, uy], "highest_m":
        [x, y], "n_points", "clipped_by_roi": [face, ...]}`` in the board frame, plain floats,
        ints and strings (ready for JSON); ``height_se_m`` is H's standard error from the depth
        noise around the highest cell (``pinsa.perception.measure``), ``null`` when it cannot
        be estimated; the faces are ``x_min``, ``x_max``, ``y_min``, ``y_max`` and ``top``,
        ``[]`` when the dough lies clear of them all.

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
    clipped = roi_touched(cloud, cfg.roi_m)
    if clipped and not job.quiet:
        print(_clipping_warning(job.cloud_path, clipped, cfg.roi_m), file=sys.stderr)
    return {
        "height_m": state.height_m,
        # JSON has no NaN: an unknown standard error is null
        "height_se_m": state.height_se_m if math.isfinite(state.height_se_m) else None,
        "centroid_m": list(state.centroid_xy_m),
        "axis": list(state.axis_xy),
        "highest_m": list(state.highest_xy_m),
        "n_points": state.n_points,
        "clipped_by_roi": list(clipped),
    }
