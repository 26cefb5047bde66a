"""Frozen values that cross a seam: camera frames, dough clouds and states, presses, results.

Frames (DESIGN.md 2): ``camera`` is the depth camera's optical frame (OpenCV convention: x right,
y down, z forward, as pyk4a's point cloud); ``board`` has its origin at the centre of the working
area, z up and the board surface at z = 0; ``world`` is the robot base.

Hand yaw, the one convention everywhere (strategies, the dough model, the robots): ``yaw_rad`` is
the angle about board +z from board +x to the direction the fingers point (the hand's ``u`` axis,
``(cos yaw, sin yaw)``). The TCP is the middle fingertip; the palm lies behind it, towards -u, and
the thumb on the left (+v, a right hand palm down). The robot adds the board's yaw in the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.floating]


@dataclass(frozen=True)
class Intrinsics:
    """Intrinsics of a depth image: pinhole, pixels, and the lens distortion.

    ``distortion`` is OpenCV's coefficient vector (the rational model of the Azure Kinect is
    ``k1 k2 p1 p2 k3 k4 k5 k6``); empty for an ideal pinhole (the simulated camera).
    ``pinsa.station.lens`` turns pixels into rays with it.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = ()

    @property
    def distorted(self) -> bool:
        """Whether the lens has any distortion (a non-zero coefficient)."""
        return any(c != 0.0 for c in self.distortion)

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class Frame:
    """One capture of the depth camera.

    Attributes:
        depth_m: (H, W) float32 depth along the optical axis, metres; 0 where invalid.
        points_m: (H, W, 3) float32 point cloud in the camera frame, metres; 0 where invalid.
        image: (H, W) uint8 IR/intensity image, registered with the depth (marker detection).
        intrinsics: the depth camera's intrinsics.
        timestamp_s: capture time on the station clock.
    """

    depth_m: FloatArray
    points_m: FloatArray
    image: NDArray[np.uint8]
    intrinsics: Intrinsics
    timestamp_s: float


@dataclass(frozen=True)
class Plane:
    """A plane ``normal . p + offset_m = 0`` with a unit normal pointing up (+z of the board)."""

    normal: tuple[float, float, float]
    offset_m: float

    def distance_m(self, points: FloatArray) -> NDArray[np.float64]:
        """Signed distance of (N, 3) points above the plane."""
        return np.asarray(points, dtype=float) @ np.asarray(self.normal) + self.offset_m


@dataclass(frozen=True, eq=False)
class DoughCloud:
    """The dough's points in the board frame, after ROI crop and board-plane removal.

    Attributes:
        points_m: (N, 3) board-frame points, z measured above the fitted board plane.
        plane: the board plane fitted in the ROI (board frame, before levelling).
        n_roi_points: valid points in the ROI before plane removal.
        viewpoint_m: the camera centre in the same coordinates as ``points_m`` (board xy, z above
            the fitted plane), or None when unknown; ``perception.measure`` uses it to fill in
            the part of the footprint the dough hides from the camera.
    """

    points_m: NDArray[np.float64]
    plane: Plane
    n_roi_points: int
    viewpoint_m: tuple[float, float, float] | None = None


#: The pixel-less image arrays of a ``FieldFrame``.
_NO_DEPTH = np.zeros((0, 0), dtype=np.float32)
_NO_POINTS = np.zeros((0, 0, 3), dtype=np.float32)
_NO_IMAGE = np.zeros((0, 0), dtype=np.uint8)


@dataclass(frozen=True, eq=False)
class FieldFrame(Frame):
    """A look of the model station's camera (``pinsa.sim.model``): the true field, no pixels.

    ``cloud`` is the dough model's cells above the board as board-frame points, the camera's
    frame being the board's; the depth, point and image arrays are empty and the intrinsics
    0 x 0. ``pinsa.perception.field.FieldPerception`` measures it.
    """

    cloud: DoughCloud | None = None

    @classmethod
    def of(cls, cloud: DoughCloud, timestamp_s: float) -> FieldFrame:
        """The frame holding ``cloud``, stamped ``timestamp_s``."""
        return cls(
            _NO_DEPTH,
            _NO_POINTS,
            _NO_IMAGE,
            Intrinsics(0, 0, 1.0, 1.0, 0.0, 0.0),
            timestamp_s,
            cloud,
        )


@dataclass(frozen=True, eq=False)
class DoughState:
    """What a strategy knows about the dough after one scan.

    Attributes:
        height_m: dough height H (robust max of z, see ``perception.measure``).
        highest_xy_m: board-frame xy of the highest point.
        centroid_xy_m: board-frame xy centroid of the dough's footprint.
        axis_xy: unit principal axis of the footprint (the spine).
        n_points: number of dough points.
        cloud: the segmented cloud it was measured from.
        height_se_m: standard error of ``height_m`` (from the fused frames of a burst, or from
            the depth noise around the highest cell of one frame); NaN when unknown.
    """

    height_m: float
    highest_xy_m: tuple[float, float]
    centroid_xy_m: tuple[float, float]
    axis_xy: tuple[float, float]
    n_points: int
    cloud: DoughCloud
    height_se_m: float = math.nan

    @property
    def yaw_rad(self) -> float:
        """The hand yaw (module docstring) with the fingers along the spine ``axis_xy``.

        The paper's strategies press every point of a scan with it.
        """
        return float(np.arctan2(self.axis_xy[1], self.axis_xy[0]))


@dataclass(frozen=True)
class PressPoint:
    """One press a strategy asks for, in the board frame.

    Attributes:
        xy_m: board-frame xy of the TCP (middle fingertip) at the bottom of the press.
        yaw_rad: hand yaw (see the module docstring: the direction the fingers point, about
            board +z from board +x).
        source: why this point (``highest``, ``predicted``, ``random``, ``spine``...).
        note: a remark of the planner, e.g. that the point was clipped into the workspace.
    """

    xy_m: tuple[float, float]
    yaw_rad: float
    source: str = "highest"
    note: str = ""


@dataclass(frozen=True)
class PressResult:
    """What the robot reports after one press primitive (reach, press, clear).

    Attributes:
        point: the press that was asked for.
        ok: False when the press stopped part-way (protective stop, timeout).
        duration_s: time the primitive took on the station clock.
        message: why it failed, when it did.
    """

    point: PressPoint
    ok: bool
    duration_s: float
    message: str = ""


@dataclass(frozen=True)
class MotionResult:
    """A move (e.g. to Home) and its duration on the station clock."""

    ok: bool
    duration_s: float
    message: str = ""


@dataclass(frozen=True)
class Calibration:
    """Camera extrinsics found from the markers.

    Attributes:
        T_board_camera: maps camera-frame points to the board frame.
        T_world_camera: maps camera-frame points to the robot base frame.
        reprojection_px: RMS reprojection error of the marker corners.
        markers_seen: ids of the markers used.
    """

    T_board_camera: NDArray[np.float64]
    T_world_camera: NDArray[np.float64]
    reprojection_px: float
    markers_seen: tuple[int, ...] = field(default=())
