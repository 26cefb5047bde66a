"""Rendered test scenes for the perception tests, cached: each render costs ~0.1 s."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pinsa.geometry import make_transform, rot_x, rot_y
from pinsa.perception.measure import principal_axis
from pinsa.testing.clouds import (
    DEFAULT_CLUTTER,
    Artifacts,
    board_plane_in,
    default_view,
    dome_heights,
    render_cloud,
)
from pinsa.types import Intrinsics

GRID_X = np.arange(-0.2, 0.2001, 0.002)
DEFAULT_ARTIFACTS = Artifacts()
GRID_Y = GRID_X.copy()


@dataclass(frozen=True, eq=False)
class Scene:
    cloud: np.ndarray  # (H, W, 3) float32, camera frame
    T_true: np.ndarray  # the pose the cloud was rendered with
    T_used: np.ndarray  # the extrinsics handed to the segmentation
    heights: np.ndarray  # (ny, nx) dough heights on GRID_X/GRID_Y
    intrinsics: Intrinsics
    yaw_rad: float

    @property
    def plane(self) -> np.ndarray:
        """True board plane (nx, ny, nz, offset) in the frame of T_used."""
        return board_plane_in(self.T_used, self.T_true)

    @property
    def peak_m(self) -> float:
        return float(self.heights.max())

    def truth_footprint(self, above_m: float = 0.003) -> tuple[tuple[float, float], tuple]:
        X, Y = np.meshgrid(GRID_X, GRID_Y)
        fp = self.heights > above_m
        return principal_axis(np.column_stack([X[fp], Y[fp]]))


def extrinsics_error() -> np.ndarray:
    """A marker-calibration-sized error: 0.4° and 0.3° tilts and a 4 mm offset."""
    return make_transform(rot_x(np.radians(0.4)) @ rot_y(np.radians(-0.3)), [0.002, -0.001, 0.004])


@lru_cache(maxsize=16)
def scene(
    seed: int = 0,
    *,
    peak_m: float = 0.05,
    semi_axes_m: tuple[float, float] = (0.085, 0.055),
    center_xy_m: tuple[float, float] = (0.02, -0.01),
    yaw_rad: float = 0.5,
    exponent: float = 0.6,
    lumps: int = 4,
    noise_m: float = 0.0015,
    artifacts: Artifacts = DEFAULT_ARTIFACTS,
    clutter: bool = True,
    wrong_extrinsics: bool = False,
) -> Scene:
    rng = np.random.default_rng(seed)
    T_true, K = default_view()
    h = dome_heights(
        GRID_X,
        GRID_Y,
        center_xy_m=center_xy_m,
        semi_axes_m=semi_axes_m,
        yaw_rad=yaw_rad,
        peak_m=peak_m,
        exponent=exponent,
        lumps=lumps,
        rng=rng,
    )
    cloud = render_cloud(
        h,
        GRID_X,
        GRID_Y,
        T_true,
        K,
        rng,
        noise_m=noise_m,
        outliers=artifacts,
        clutter=DEFAULT_CLUTTER if clutter else (),
    )
    cloud.setflags(write=False)  # shared between tests
    T_used = extrinsics_error() @ T_true if wrong_extrinsics else T_true
    return Scene(cloud, T_true, T_used, h, K, yaw_rad)


def axis_error_deg(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Angle between two undirected axes, degrees."""
    d = abs(np.degrees(np.arctan2(a[1], a[0]) - np.arctan2(b[1], b[0]))) % 180.0
    return float(min(d, 180.0 - d))
