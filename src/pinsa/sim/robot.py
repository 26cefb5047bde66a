"""Simulated A0509-class arm: inverse kinematics, jerk-limited trajectories, timing profiles."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotConfig:
    """Placeholder: the scene helper replaces this module."""

    approach_height_m: float = 0.10
