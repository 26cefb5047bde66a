"""``[robot] backend = "none"``: a dry run. Every target is checked and kept; nothing moves.

On a real station this is the first thing to run after calibrating: the camera looks, the
strategy plans, every press goes through the same safety envelope as on the arm, and the plan is
printed and drawn. The loop sees ``moves = False`` and stops after the first plan.

Example:
    >>> import numpy as np
    >>> from pinsa.station.safety import SafetyEnvelope
    >>> from pinsa.types import PressPoint
    >>> robot = DryRunRobot(SafetyEnvelope(workspace_m=(-0.2, 0.2, -0.2, 0.2)))
    >>> T_world_board = np.eye(4); T_world_board[0, 3] = 0.45
    >>> robot.connect(); robot.set_board_frame(T_world_board)
    >>> robot.press(PressPoint((0.05, 0.0), 0.0)).message
    'dry run: checked, not pressed'
    >>> [round(float(v), 3) for v in robot.planned[0].bottom_world_m]
    [0.5, 0.0, 0.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pinsa.config import StationConfig
from pinsa.station.base import Clock, Robot
from pinsa.station.safety import SafetyEnvelope
from pinsa.types import MotionResult, PressPoint, PressResult


@dataclass(frozen=True)
class PlannedPress:
    """A press the dry run accepted: the board-frame point and the world targets it implies."""

    point: PressPoint
    approach_world_m: np.ndarray
    bottom_world_m: np.ndarray
    yaw_world_rad: float


class DryRunRobot(Robot):
    """A robot that checks targets against the envelope and records them, and never moves."""

    moves = False

    def __init__(self, envelope: SafetyEnvelope) -> None:
        super().__init__(envelope)
        self.planned: list[PlannedPress] = []

    def describe(self) -> dict[str, str]:
        """A dry run has no robot to describe."""
        return {"robot": "none (dry run: plans are checked and shown, nothing moves)"}

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _press(
        self,
        point: PressPoint,
        approach_world: np.ndarray,
        bottom_world: np.ndarray,
        yaw_world_rad: float,
    ) -> PressResult:
        self.planned.append(PlannedPress(point, approach_world, bottom_world, yaw_world_rad))
        return PressResult(point, ok=True, duration_s=0.0, message="dry run: checked, not pressed")

    def _home(self) -> MotionResult:
        return MotionResult(ok=True, duration_s=0.0, message="dry run")

    @property
    def at_home(self) -> bool:
        """Always: the arm of a dry run stays wherever it is, out of the way."""
        return True


def open_dry_run(config: StationConfig, envelope: SafetyEnvelope, clock: Clock) -> DryRunRobot:
    """The factory's builder for ``[robot] backend = "none"``."""
    return DryRunRobot(envelope)
