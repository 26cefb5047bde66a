"""The safe envelope every motion target is checked against before the robot moves (DESIGN.md 6)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pinsa.config import StationConfig
from pinsa.errors import SafetyError
from pinsa.geometry import apply, invert
from pinsa.station.arm import MIN_REACH_M, REACH_M


@dataclass(frozen=True)
class SafetyEnvelope:
    """Limits a motion target must satisfy.

    Attributes:
        workspace_m: board-frame (xmin, xmax, ymin, ymax) where the TCP may press.
        approach_height_m: TCP height above the board for reach and clear.
        max_height_m: highest TCP target above the board.
        below_board_tol_m: how far below the board surface a target may be (contact tolerance).
        reach_m: maximum distance from the robot base (world origin) to a TCP target.
        min_reach_m: minimum horizontal distance from the base axis (singularity, self-collision).
    """

    workspace_m: tuple[float, float, float, float]
    approach_height_m: float = 0.10
    max_height_m: float = 0.40
    below_board_tol_m: float = 0.002
    reach_m: float = REACH_M
    min_reach_m: float = MIN_REACH_M

    def check_press_xy(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Check a board-frame press point.

        Raises:
            SafetyError: non-finite, or outside the workspace box.
        """
        if not all(math.isfinite(v) for v in (x_m, y_m, yaw_rad)):
            raise SafetyError(f"press target ({x_m}, {y_m}, yaw {yaw_rad}) is not finite")
        x0, x1, y0, y1 = self.workspace_m
        if not (x0 <= x_m <= x1 and y0 <= y_m <= y1):
            raise SafetyError(
                f"press target ({x_m:.3f}, {y_m:.3f}) m is outside the board workspace "
                f"x [{x0}, {x1}], y [{y0}, {y1}]; nothing moved"
            )

    def check_world_target(self, p_world: np.ndarray, T_world_board: np.ndarray) -> None:
        """Check a world-frame TCP target: finite, not below the board, within reach.

        Raises:
            SafetyError: the target violates a limit.
        """
        p = np.asarray(p_world, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise SafetyError(f"TCP target {p.tolist()} is not a finite 3-vector; nothing moved")
        z_board = float(apply(invert(T_world_board), p)[2])
        if z_board < -self.below_board_tol_m:
            raise SafetyError(
                f"TCP target is {-z_board * 1000:.1f} mm below the board surface "
                f"(tolerance {self.below_board_tol_m * 1000:.1f} mm); nothing moved"
            )
        if z_board > self.max_height_m:
            raise SafetyError(f"TCP target {z_board:.3f} m above the board exceeds max_height_m")
        r = float(np.linalg.norm(p))
        if r > self.reach_m:
            raise SafetyError(f"TCP target {r:.3f} m from the base exceeds reach {self.reach_m} m")
        if float(np.hypot(p[0], p[1])) < self.min_reach_m:
            raise SafetyError("TCP target too close to the base axis; nothing moved")


def safety_envelope(config: StationConfig) -> SafetyEnvelope:
    """The station's envelope: the board workspace and the robot's approach height.

    Every robot backend (simulated, Doosan, dry run) checks its targets against this one.
    """
    return SafetyEnvelope(
        workspace_m=config.board.workspace_m, approach_height_m=config.robot.approach_height_m
    )
