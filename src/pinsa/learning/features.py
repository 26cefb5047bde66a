"""How a dough state and a press become a predictor's input and target (paper 5).

The feature frame shared by both predictor models (``pinsa.learning.predictor``,
``pinsa.learning.heatmap``): the 35 x 35 height matrix of 1 cm squares around the dough's
centroid, in the hand's frame or the board's, press and target relative to the centroid and
scaled to order one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.errors import InputError, PerceptionError
from pinsa.perception.heightmap import height_map
from pinsa.perception.measure import measure
from pinsa.types import DoughCloud

#: The predictor models a ``FeatureSpec`` may name.
MODELS = ("heatmap", "mlp")

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class FeatureSpec:
    """How a dough state and a press become the network's input.

    Attributes:
        cells: the height matrix is cells x cells (35 in the paper).
        cell_m: side of one square (1 cm in the paper).
        method: height-map method, ``bin`` (fast) or ``delaunay`` (the paper's).
        frame: ``hand`` (axes along the press yaw) or ``board`` (the paper's axes).
        height_scale_m: heights are divided by this.
        xy_scale_m: centroid-relative xy (press and target) are divided by this.
        hidden: hidden ReLU units (128 in the paper).
        prior: ``excluding`` (outputs correct the highest point outside the pressed disc) or
            ``none`` (outputs are the xy, as in the paper).
        prior_radius_m: radius of the pressed disc the prior excludes.
        model: ``heatmap`` (beyond the paper) or ``mlp`` (the paper's network).
        twin: the heat map also reads a dough model's forecast of the press.
        width: channels of the heat-map network's convolutions.
    """

    cells: int = 35
    cell_m: float = 0.01
    method: str = "bin"
    frame: str = "hand"
    height_scale_m: float = 0.02
    xy_scale_m: float = 0.05
    hidden: int = 128
    prior: str = "excluding"
    prior_radius_m: float = 0.01
    model: str = "heatmap"
    twin: bool = True
    width: int = 16

    @property
    def n_inputs(self) -> int:
        """cells^2 + 2 (1227 in the paper)."""
        return self.cells * self.cells + 2

    def validate(self) -> None:
        """Check the spec.

        Raises:
            InputError: a value out of range.
        """
        if self.cells < 3 or self.cells % 2 == 0:
            raise InputError(f"feature cells must be odd and >= 3, got {self.cells}")
        if self.method not in ("bin", "delaunay"):
            raise InputError(f"height-map method must be 'bin' or 'delaunay', got {self.method!r}")
        if self.frame not in ("hand", "board"):
            raise InputError(f"feature frame must be 'hand' or 'board', got {self.frame!r}")
        if not (self.cell_m > 0 and self.height_scale_m > 0 and self.xy_scale_m > 0):
            raise InputError("cell_m, height_scale_m and xy_scale_m must be positive")
        if self.hidden < 1:
            raise InputError(f"hidden units must be >= 1, got {self.hidden}")
        if self.prior not in ("excluding", "none"):
            raise InputError(f"prior must be 'excluding' or 'none', got {self.prior!r}")
        if not self.prior_radius_m >= 0:
            raise InputError(f"prior_radius_m must be >= 0, got {self.prior_radius_m}")
        if self.model not in MODELS:
            names = ", ".join(MODELS)
            raise InputError(f"predictor model must be one of {names}, got {self.model!r}")
        if self.width < 1:
            raise InputError(f"heat-map width must be >= 1, got {self.width}")


def _rot(angle_rad: float) -> F64:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


def frame_rotation(spec: FeatureSpec, yaw_rad: float) -> F64:
    """The 2x2 rotation R with ``xy_board - centroid = R @ xy_feature``."""
    return _rot(yaw_rad) if spec.frame == "hand" else np.eye(2)


def features(
    spec: FeatureSpec,
    points_m: ArrayLike,
    centroid_xy_m: ArrayLike,
    yaw_rad: float,
    press_xy_m: ArrayLike,
) -> NDArray[np.float32]:
    """The network input for one press: scaled height matrix (row-major) and press xy.

    Args:
        spec: the feature layout.
        points_m: (N, 3) dough points in the board frame.
        centroid_xy_m: centre of the height matrix (the dough's centroid).
        yaw_rad: the hand yaw of the press (used by ``frame="hand"``).
        press_xy_m: board-frame press point.

    Returns:
        (cells^2 + 2,) float32.
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(centroid_xy_m, dtype=np.float64)
    R = frame_rotation(spec, yaw_rad)
    local = pts.copy()
    local[:, :2] = (pts[:, :2] - c) @ R  # rows times R == R^T applied to each point
    if spec.method == "delaunay":
        Z = height_map(local, (0.0, 0.0), spec.cells, spec.cell_m, method="delaunay")
    else:
        Z = height_map(local, (0.0, 0.0), spec.cells, spec.cell_m, method="bin")
    press = R.T @ (np.asarray(press_xy_m, dtype=np.float64) - c)
    out = np.empty(spec.n_inputs, dtype=np.float32)
    out[:-2] = np.asarray(Z, dtype=np.float64).ravel() / spec.height_scale_m
    out[-2:] = press / spec.xy_scale_m
    return out


def unscale_features(spec: FeatureSpec, x: NDArray[np.float32]) -> tuple[F64, F64]:
    """A ``features`` row back in metres: the (cells, cells) height matrix and the press xy."""
    n = spec.cells
    matrix = np.asarray(x[:-2], dtype=np.float64).reshape(n, n) * spec.height_scale_m
    return matrix, np.asarray(x[-2:], dtype=np.float64) * spec.xy_scale_m


def encode_target(
    spec: FeatureSpec, target_xy_m: ArrayLike, centroid_xy_m: ArrayLike, yaw_rad: float
) -> NDArray[np.float32]:
    """A board-frame target xy as the network's scaled, centroid-relative output."""
    R = frame_rotation(spec, yaw_rad)
    rel = R.T @ (np.asarray(target_xy_m, dtype=np.float64) - np.asarray(centroid_xy_m))
    return (rel / spec.xy_scale_m).astype(np.float32)


def decode_output(
    spec: FeatureSpec, output: ArrayLike, centroid_xy_m: ArrayLike, yaw_rad: float
) -> F64:
    """The inverse of ``encode_target``: network output -> board-frame xy."""
    R = frame_rotation(spec, yaw_rad)
    rel = np.asarray(output, dtype=np.float64) * spec.xy_scale_m
    return np.asarray(centroid_xy_m, dtype=np.float64) + R @ rel


def highest_excluding(
    cloud: DoughCloud, press_xy_m: ArrayLike, radius_m: float
) -> tuple[float, float]:
    """The highest point (as ``perception.measure`` finds it) outside a disc around the press.

    Falls back to the highest point of the whole cloud when too little lies outside the disc.
    """
    p = np.asarray(cloud.points_m, dtype=np.float64)
    px, py = (float(v) for v in np.asarray(press_xy_m, dtype=np.float64).reshape(2))
    keep = np.hypot(p[:, 0] - px, p[:, 1] - py) > radius_m
    if keep.sum() >= 30:
        try:
            return measure(DoughCloud(p[keep], cloud.plane, cloud.n_roi_points)).highest_xy_m
        except PerceptionError:
            pass
    return measure(cloud).highest_xy_m


def prior_output(
    spec: FeatureSpec,
    cloud: DoughCloud,
    centroid_xy_m: ArrayLike,
    yaw_rad: float,
    press_xy_m: ArrayLike,
) -> NDArray[np.float32]:
    """The prior the network's outputs are added to, in output units (zeros for no prior)."""
    if spec.prior == "none":
        return np.zeros(2, dtype=np.float32)
    xy = highest_excluding(cloud, press_xy_m, spec.prior_radius_m)
    return encode_target(spec, xy, centroid_xy_m, yaw_rad)
