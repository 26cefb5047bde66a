"""Per scan, camera to state: the marker calibration, the frame checks, segment and measure.

``CameraPerception`` is the paper's perception (section 3.1) as the loop uses it: the camera's
extrinsics from the two ArUco markers, then for every frame the checks that keep a dropped or
noisy frame from giving a wrong state (``check_frame``), segmentation and measurement. Around it:
``CalibrationFile`` keeps the last good calibration for a restart, ``check_state`` refuses a state
no press may come from, ``roi_edge`` says when the dough reaches past the crop's side.

The loop takes any object with ``calibrate`` and ``measure``, so a test or a learned perception
can stand in for ``CameraPerception`` without touching the loop.
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from pinsa.atomic import write_json_atomic
from pinsa.config import StationConfig
from pinsa.errors import InputError, PerceptionError
from pinsa.geometry import check_transform
from pinsa.perception.markers import calibrate
from pinsa.perception.measure import measure
from pinsa.perception.segment import roi_touched, segment_dough
from pinsa.station.lens import pixel_rays
from pinsa.types import Calibration, DoughState, Frame

#: Nothing can be seen this far under the board surface; points there are noise.
BELOW_BOARD_M = 0.01
#: The board plane fitted in the depth may tilt this much from the calibrated board's z ...
MAX_PLANE_TILT_DEG = 2.0
#: ... and lie this far from z = 0 before the calibration is taken not to fit the scene.
MAX_PLANE_OFFSET_M = 0.01


class FrameRejectedError(PerceptionError):
    """A frame the loop will not measure from (empty, partly dropped, too noisy)."""


class CameraPerception:
    """The paper's perception: markers for the extrinsics, then segment and measure each frame.

    Before a frame is segmented it is checked (``check_frame``): a frame with no depth, with
    too little of the board ROI covered, or with points under the board is rejected, so a
    dropped or noisy frame cannot give a wrong state.

    """

    def __init__(self, config: StationConfig) -> None:
        self.config = config
        self._roi_pixels: tuple[int, np.ndarray] | None = None

    def calibrate(self, frame: Frame) -> Calibration:
        """Camera extrinsics from the two ArUco markers in the frame's image."""
        return calibrate(frame.image, frame.intrinsics, self.config.markers, self.config.board)

    def measure(
        self, frame: Frame, calibration: Calibration, rng: np.random.Generator
    ) -> DoughState:
        """Check the frame, then segment the dough out of its cloud and measure it.

        Raises:
            FrameRejectedError: the frame fails ``check_frame``.
            PerceptionError: no board plane or no dough in it.
        """
        self.check_frame(frame, calibration)
        cloud = segment_dough(
            frame.points_m, calibration.T_board_camera, self.config.perception, rng
        )
        return measure(cloud)

    def roi_pixels(self, frame: Frame, calibration: Calibration) -> np.ndarray:
        """Flat indices of the pixels whose ray meets the board inside the ROI (cached)."""
        key = id(calibration)
        if self._roi_pixels is not None and self._roi_pixels[0] == key:
            return self._roi_pixels[1]
        T = calibration.T_board_camera
        rays = pixel_rays(frame.intrinsics).reshape(-1, 3).astype(np.float64)
        d = rays @ T[:3, :3].T
        t = T[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -t[2] / d[:, 2]
        x = t[0] + s * d[:, 0]
        y = t[1] + s * d[:, 1]
        x0, x1, y0, y1 = self.config.perception.roi_m[:4]
        hit = (s > 0) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        idx = np.flatnonzero(hit)
        self._roi_pixels = (key, idx)
        return idx

    def check_frame(self, frame: Frame, calibration: Calibration) -> None:
        """Reject a frame that is empty, partly dropped or too noisy to measure from.

        Raises:
            FrameRejectedError: with the figure that failed and its limit.
        """
        task = self.config.task
        depth = np.asarray(frame.depth_m).reshape(-1)
        if depth.size == 0 or not np.any(depth > 0):
            raise FrameRejectedError("frame rejected: no valid depth at all (an empty frame)")
        idx = self.roi_pixels(frame, calibration)
        if idx.size == 0:
            raise FrameRejectedError(
                "frame rejected: the calibration puts no pixel on the board ROI"
            )
        ok = depth[idx] > 0
        fraction = float(ok.mean())
        if fraction < task.min_valid_fraction:
            raise FrameRejectedError(
                f"frame rejected: only {fraction:.0%} of the board ROI has depth (need "
                f"{task.min_valid_fraction:.0%}): part of the frame was dropped"
            )
        pts = np.asarray(frame.points_m).reshape(-1, 3)[idx[ok]]
        z = pts @ calibration.T_board_camera[2, :3] + calibration.T_board_camera[2, 3]
        below = float(np.mean(z < -BELOW_BOARD_M))
        if below > task.max_below_board_fraction:
            raise FrameRejectedError(
                f"frame rejected: {below:.1%} of the ROI points lie over "
                f"{BELOW_BOARD_M * 100:.0f} cm under the board (limit "
                f"{task.max_below_board_fraction:.1%}): a noise burst or a calibration that "
                "no longer fits"
            )


def _layout(config: StationConfig) -> dict[str, Any]:
    """What a calibration depends on: the camera's intrinsics and the marker and board layout."""
    c, m, b = config.camera, config.markers, config.board
    return {
        "intrinsics": [c.width, c.height, c.fx, c.fy, c.cx, c.cy],
        "dictionary": m.dictionary,
        "markers": [[k.id, k.size_m, list(k.center_m), k.yaw_deg] for k in (m.board, m.base)],
        "board": [list(b.origin_world_m), b.yaw_deg],
    }


class CalibrationFile:
    """The last good calibration, kept in a JSON file so a restart can use it.

    Only a two-marker calibration is saved (written atomically). It is loaded back only when it
    was made for the same intrinsics and marker/board layout and its transforms are rigid; the
    loop then still checks every scan's board plane against it (``MAX_PLANE_TILT_DEG``), which
    catches a camera that was moved since (not one shifted within the board's plane).

    Args:
        path: the JSON file (``[task] calibration_file``).
        config: the station (for the layout the calibration must match).
    """

    FORMAT_VERSION = 1

    def __init__(self, path: str | Path, config: StationConfig) -> None:
        self.path = Path(path)
        self.layout = json.loads(json.dumps(_layout(config)))

    def save(self, calibration: Calibration) -> None:
        """Keep ``calibration`` as the last good one.

        Raises:
            InputError: the file cannot be written.
        """
        write_json_atomic(
            self.path,
            {
                "format_version": self.FORMAT_VERSION,
                "kind": "pinsa calibration",
                "saved_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "layout": self.layout,
                "T_board_camera": calibration.T_board_camera.tolist(),
                "T_world_camera": calibration.T_world_camera.tolist(),
                "reprojection_px": calibration.reprojection_px,
                "markers_seen": list(calibration.markers_seen),
            },
        )

    def load(self) -> tuple[Calibration | None, str]:
        """The kept calibration, or None and why not (missing, unreadable, another layout)."""
        where = str(self.path)
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None, f"{where} does not exist yet"
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            return None, f"{where} is unreadable ({type(exc).__name__})"
        try:
            if not isinstance(doc, dict) or doc.get("kind") != "pinsa calibration":
                return None, f"{where} is not a pinsa calibration file"
            if doc.get("format_version") != self.FORMAT_VERSION:
                return None, f"{where} has format_version {doc.get('format_version')!r}"
            if doc.get("layout") != self.layout:
                return None, f"{where} was made for another camera or marker/board layout"
            T_bc = check_transform(doc["T_board_camera"], f"{where} T_board_camera")
            T_wc = check_transform(doc["T_world_camera"], f"{where} T_world_camera")
            rms = float(doc["reprojection_px"])
            seen = tuple(int(i) for i in doc["markers_seen"])
        except (InputError, KeyError, TypeError, ValueError) as exc:
            return None, f"{where} is malformed ({str(exc) or type(exc).__name__})"
        if not math.isfinite(rms) or rms < 0:
            return None, f"{where} is malformed (reprojection_px {rms})"
        return Calibration(T_bc, T_wc, rms, seen), f"{where}, saved {doc.get('saved_utc')}"


class CalibrationMismatchError(PerceptionError):
    """The board plane seen in the depth does not lie where the calibration puts the board."""


def check_state(state: DoughState) -> None:
    """Refuse a state no press may come from: non-finite values, a board plane off the board.

    The plane check catches a calibration that no longer fits the scene (a camera moved since
    a kept calibration was made); it cannot see a shift within the board's own plane.

    Raises:
        PerceptionError: a non-finite state (``CalibrationMismatchError`` for the plane).
    """
    values = (state.height_m, *state.highest_xy_m, *state.centroid_xy_m, *state.axis_xy)
    if not all(math.isfinite(v) for v in values):
        raise PerceptionError(f"the measured state is not finite: {values}")
    n = np.asarray(state.cloud.plane.normal, dtype=float)
    tilt = math.degrees(
        math.acos(min(1.0, abs(float(n[2])) / max(float(np.linalg.norm(n)), 1e-12)))
    )
    offset = abs(float(state.cloud.plane.offset_m))
    if tilt > MAX_PLANE_TILT_DEG or offset > MAX_PLANE_OFFSET_M:
        raise CalibrationMismatchError(
            f"the board plane in the depth is {tilt:.1f} deg and {offset * 1000:.0f} mm off the "
            f"calibrated board (limits {MAX_PLANE_TILT_DEG:.0f} deg, "
            f"{MAX_PLANE_OFFSET_M * 1000:.0f} mm): the calibration does not fit the scene"
        )


def roi_edge(state: DoughState, roi_m: tuple[float, ...]) -> str:
    """Why the dough may reach past the ROI's side (its state is incomplete), or ''.

    The sides are ``pinsa.perception.segment.roi_touched``'s (``ROI_EDGE_POINTS`` points
    within ``ROI_EDGE_MARGIN_M``), the same test ``pinsa segment`` reports as
    ``clipped_by_roi``; the top is left to the station file's check that ``roi_m`` stands
    above the tallest dough (``pinsa.config``).

    Args:
        state: the measured state.
        roi_m: the ``[perception] roi_m`` box (its xy sides are used).
    """
    x0, x1, y0, y1 = roi_m[:4]
    where = {"x_min": f"x = {x0:+.3f}", "x_max": f"x = {x1:+.3f}"}
    where |= {"y_min": f"y = {y0:+.3f}", "y_max": f"y = {y1:+.3f}"}
    for face in roi_touched(state.cloud, roi_m):
        if face in where:
            return (
                f"the dough reaches the ROI's side at {where[face]} m: part of it may lie beyond "
                "what the camera crops"
            )
    return ""
