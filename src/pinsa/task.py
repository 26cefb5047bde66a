"""When a flattening ends: flat (paper 2), the press budget spent, or stalled (DESIGN.md 6).

One ``Task`` holds the end rules, so the loop and the collector end a dough by the same rules.

Flat means flat. The paper stops at the first scan whose measured ``H <= H_th``; but H is
measured with noise and a robust-max estimator that sits on the threshold: on the simulated
station 13 of 20 Greedy and 8 of 20 twin-search episodes that stopped so were truly at or below
25 mm. With ``[task] confirm_frames`` > 0 a measured H is decisive only when it was fused from
at least that many frames, and flat needs

    H + flat_margin_sigma * SE(H) + flat_bias_m <= H_th

(``flat_margin``). A scan of fewer frames whose H says flat is confirmed first (the loop takes a
fused burst, ``needs_confirmation``). The SE covers the noise the burst leaves; ``flat_bias_m``
what averaging cannot remove: near H_th a fused H reads the true top 0.48 +- 0.52 mm low (its
error and a single frame's correlate 0.78; a scan's and the next one's 0.59), so the default
1.0 mm takes the 95th percentile (1.40 mm) less 2 SE. A measurement without a standard error
(NaN: a scripted perception, or the collector's model backend, whose H is the true field's) is
taken at its word: the paper's rule. ``confirm_frames = 0`` is the paper's rule everywhere.

Measured (``pinsa bench --strategies greedy,twin-search --seeds 20``, ``paper`` timing, seeds
0-19, the fast renderer), paper's rule -> ``confirm_frames = 5``: truly flat 13/20 -> 19/20
(Greedy), 8/20 -> 19/20 (twin-search); N_a 29.4 -> 32.1 and 22.6 -> 26.3; T 236 -> 259 s and
105 -> 136 s. The extra presses are what it takes to be flat. twin-search's extra time came from
planning for H_th itself: it stopped planning just above what the rule accepts and then pressed
one point a scan. Planning for H_th less the margin (``Task.aim_m``, 23.6 mm; what the planners
are now given) gave 20/20 truly flat at N_a 24.6, T 107 s. So the rule is the default.

Example:
    >>> task = Task(TaskConfig(max_presses=3, confirm_frames=5, flat_bias_m=0.001))
    >>> task.outcome([0.05, 0.04], presses=1) is None
    True
    >>> task.outcome([0.05, 0.04, 0.024], presses=2)[0]  # no standard error: the paper's rule
    'flat'
    >>> task.needs_confirmation(0.0249, height_se_m=0.0004, frames=1)
    True
    >>> task.outcome([0.05, 0.0245], 2, height_se_m=0.0002, frames=5) is None  # within the margin
    True
    >>> task.outcome([0.05, 0.0232], 2, height_se_m=0.0002, frames=5)[1]
    'H = 23.2 mm + margin 1.40 mm <= 25.0 mm (5 frames fused)'
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pinsa.config import TaskConfig

#: H's standard error from a 5-frame burst near H_th on the simulated station (745 scans, seeds
#: 20-39; ``[task] flat_bias_m``): the margin the planners aim under (``Task.aim_m``).
TYPICAL_BURST_SE_M = 0.00019

#: From a scan whose H is within this of H_th on, every scan is a confirming burst (``[task]
#: confirm_frames``, ``Task.near_flat``). Near H_th a press lowers H by 0.1-1 mm (Greedy,
#: twin-search), so such a dough is a few presses from flat and its single frames would each need
#: a confirmation: a burst scan costs 4 more frames (0.13 s) where a confirmation costs another
#: capture and its processing.
NEAR_FLAT_BAND_M = 0.002

#: The outcomes a ``Task`` gives; the loop adds ``perception_failed`` and ``aborted``.
TASK_OUTCOMES = ("flat", "max_presses", "stalled")


@dataclass(frozen=True)
class Task:
    """The end rules of ``[task]``, checked after every scan.

    Attributes:
        config: the thresholds (H_th, the flat confirmation, press budget, stall window).
    """

    config: TaskConfig

    def confirms(self, height_se_m: float) -> bool:
        """Whether a measurement with this standard error must be decisive to end flat."""
        return self.config.confirm_frames > 0 and math.isfinite(height_se_m)

    def needs_confirmation(self, height_m: float, height_se_m: float, frames: int) -> bool:
        """Whether a scan says flat by the paper's rule but fused too few frames to decide.

        Args:
            height_m: the scan's H.
            height_se_m: its standard error (NaN: unknown, the paper's rule applies).
            frames: the frames it was fused from (1 for a single frame).
        """
        return (
            self.confirms(height_se_m)
            and frames < self.config.confirm_frames
            and height_m <= self.config.height_threshold_m
        )

    def aim_m(self) -> float:
        """The height the planners press the dough to, so that the flat rule can end it.

        H_th less the margin a confirming burst needs at its typical standard error
        (``TYPICAL_BURST_SE_M``); H_th itself under the paper's rule. A planner that aims at
        H_th stops just above what the rule accepts and then presses one point a scan.
        """
        c = self.config
        if c.confirm_frames == 0:
            return c.height_threshold_m
        return c.height_threshold_m - (c.flat_margin_sigma * TYPICAL_BURST_SE_M + c.flat_bias_m)

    def flat_margin(self, height_se_m: float) -> float:
        """How far below H_th a decisive H must lie to end flat (0 under the paper's rule)."""
        if not self.confirms(height_se_m):
            return 0.0
        c = self.config
        return c.flat_margin_sigma * height_se_m + c.flat_bias_m

    def is_flat(self, height_m: float, height_se_m: float = math.nan) -> bool:
        """The flat inequality, ``H + flat_margin(SE) <= H_th`` (module docstring).

        The one place it is written: the end rules (``outcome``) and the loop's confirming
        burst decide by it. A measurement is decisive only when fused from enough frames
        (``outcome`` checks that); this is the inequality alone.
        """
        return height_m + self.flat_margin(height_se_m) <= self.config.height_threshold_m

    def near_flat(self, height_m: float, height_se_m: float) -> bool:
        """Whether a decisive scan this close to H_th makes every later scan a burst.

        Within ``NEAR_FLAT_BAND_M`` above H_th, when the flat rule confirms (``confirms``).
        """
        return (
            self.confirms(height_se_m)
            and height_m <= self.config.height_threshold_m + NEAR_FLAT_BAND_M
        )

    def outcome(
        self,
        heights_m: Sequence[float],
        presses: int,
        height_se_m: float = math.nan,
        frames: int = 1,
    ) -> tuple[str, str] | None:
        """The outcome and its reason once the scans so far end the task, else None.

        Checked in this order: flat (``H + flat_margin <= H_th``, on a decisive measurement, see
        the module docstring), the press budget, a stall (H fell less than
        ``stall_min_drop_m`` over the last ``stall_scans`` scans).

        Args:
            heights_m: H of every scan so far, the latest last; for the stall rule they must be
                measured alike (the loop passes the trailing scans of as many frames as the
                latest: a fused H is not biased as a single frame's is).
            presses: presses made so far.
            height_se_m: the latest H's standard error (NaN: unknown, the paper's rule).
            frames: the frames the latest H was fused from.
        """
        c = self.config
        height = heights_m[-1]
        decisive = not self.confirms(height_se_m) or frames >= c.confirm_frames
        margin = self.flat_margin(height_se_m)
        if decisive and self.is_flat(height, height_se_m):
            if margin > 0.0:
                return "flat", (
                    f"H = {height * 1000:.1f} mm + margin {margin * 1000:.2f} mm <= "
                    f"{c.height_threshold_m * 1000:.1f} mm ({frames} frames fused)"
                )
            return "flat", f"H = {height * 1000:.1f} mm <= {c.height_threshold_m * 1000:.1f} mm"
        if presses >= c.max_presses:
            return "max_presses", f"press budget of {c.max_presses} spent"
        n = c.stall_scans
        if len(heights_m) >= n:
            drop = heights_m[-n] - height
            if drop < c.stall_min_drop_m:
                return "stalled", (
                    f"H fell {drop * 1000:.2f} mm over the last {n} scans "
                    f"(< {c.stall_min_drop_m * 1000:.1f} mm)"
                )
        return None
