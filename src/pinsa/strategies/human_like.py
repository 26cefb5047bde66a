"""Human-like (paper 7, Fig. 6): press along the spine every 2 cm, each point jittered, one scan."""

from __future__ import annotations

import numpy as np

from pinsa.strategies.base import Strategy
from pinsa.types import DoughState, PressPoint


class HumanLike(Strategy):
    """Presses along the principal axis through the centroid, ``spacing_m`` apart, all in one scan.

    The points span the dough's extent along the axis (the footprint's projection), centred on it;
    each gets a uniform random offset in a square of side ``jitter_m`` (the pressing areas of the
    paper's Fig. 6), so consecutive scans do not hit the same spots.
    """

    name = "human-like"
    spacing_m = 0.02
    jitter_m = 0.02

    def spine_points(self, state: DoughState) -> np.ndarray:
        """The un-jittered spine points, (K, 2), from one end of the dough to the other."""
        axis = np.asarray(state.axis_xy, dtype=float)
        centre = np.asarray(state.centroid_xy_m, dtype=float)
        s = (state.cloud.points_m[:, :2] - centre) @ axis
        s_min, s_max = float(s.min()), float(s.max())
        n = max(1, int(np.floor((s_max - s_min) / self.spacing_m)))
        # centre the n points on the extent, so both ends get the same margin
        offsets = (np.arange(n) - (n - 1) / 2.0) * self.spacing_m + (s_min + s_max) / 2.0
        return centre + offsets[:, None] * axis

    def plan(self, state: DoughState, rng: np.random.Generator) -> list[PressPoint]:
        """Jittered spine points, all pressed before the next scan."""
        base = self.spine_points(state)
        jitter = rng.uniform(-self.jitter_m / 2, self.jitter_m / 2, size=base.shape)
        pts = base + jitter
        return [PressPoint((float(x), float(y)), state.yaw_rad, "spine") for x, y in pts]
