"""When a flattening ends: flat (paper 2), the press budget spent, or stalled (DESIGN.md 6).

One ``Task`` holds the end rules, so the loop and the collector end a dough by the same rules.

Example:
    >>> task = Task(TaskConfig(max_presses=3))
    >>> task.outcome([0.05, 0.04], presses=1) is None
    True
    >>> task.outcome([0.05, 0.04, 0.024], presses=2)[0]
    'flat'
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pinsa.config import TaskConfig

#: The outcomes a ``Task`` gives; the loop adds ``perception_failed`` and ``aborted``.
TASK_OUTCOMES = ("flat", "max_presses", "stalled")


@dataclass(frozen=True)
class Task:
    """The end rules of ``[task]``, checked after every scan.

    Attributes:
        config: the thresholds (H_th, press budget, stall window).
    """

    config: TaskConfig

    def outcome(self, heights_m: Sequence[float], presses: int) -> tuple[str, str] | None:
        """The outcome and its reason once the scans so far end the task, else None.

        Checked in this order: flat (``H <= H_th``), the press budget, a stall (H fell less than
        ``stall_min_drop_m`` over the last ``stall_scans`` scans).

        Args:
            heights_m: H of every scan so far, the latest last.
            presses: presses made so far.
        """
        c = self.config
        height = heights_m[-1]
        if height <= c.height_threshold_m:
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
