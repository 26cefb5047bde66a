"""Simulated Azure Kinect class depth camera (noise model, MuJoCo rendering)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DepthNoise:
    """Placeholder: the scene helper replaces this module."""

    sigma_m_at_1m: float = 0.0015
