"""Seeded fault injection for the simulated station (DESIGN.md 6): what real hardware does wrong.

A ``FaultInjector`` sits inside ``SimCamera`` and ``SimRobot`` and, at stated rates, makes them
fail the way a Kinect and a cobot fail, so the loop's responses can be tested and counted:

==================  ==========  =================================================================
fault               drawn per   what happens
==================  ==========  =================================================================
``camera_timeout``  capture     no frame: ``HardwareError`` after the capture timeout (1 s)
``empty_frame``     capture     every depth pixel invalid (0) and a black IR image
``partial_frame``   capture     a rectangle of ``partial_frame_area`` of the image comes back
                                invalid (0), anywhere in the image
``noise_burst``     capture     depth noise ``noise_burst_factor`` times the sensor's own
                                (sunlight, multipath, a loose cable)
``marker_hidden``   capture,    the marker is covered (flour) in the IR image: drawn once for
                    marker      the board marker and once for the base marker
``press_stop``      press       a protective stop on the way down, before the hand reaches the
                                dough: the arm stops where it was, the dough is not pressed
``motion_timeout``  press       the controller times out: the arm stops where it was, during the
                                reach (dough not pressed) or the clear (dough pressed fully)
``dough_pushed``    press       after the press the dough slides sideways until
                                ``dough_pushed_out_m`` of it lies beyond the ROI's edge
==================  ==========  =================================================================

The dough model presses only down to the board, so a press stopped *part-way through the dough*
is not simulated: a stop is placed where the hand has not touched the dough yet (``press_stop``,
``motion_timeout`` in the reach) or after the full press (``motion_timeout`` in the clear).

Randomness: the injector has its own generator, spawned from the episode's, so the episode's
stream is untouched: with every rate 0 an episode is bit for bit the one without the fault layer.
Whether a fault fires is drawn from one stream (a fixed set of uniforms per capture and per press,
the same at every rate, so a higher rate fires a superset of a lower rate's faults), where and how
from a second one.

The rates are the station file's ``[faults]`` section (``pinsa.config.FaultConfig``).

Example:
    >>> from pinsa.config import parse_faults
    >>> parse_faults("camera_timeout=0.1,marker_hidden=1").marker_hidden
    1.0
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pinsa.config import FaultConfig
from pinsa.dough import Dough, DoughParams
from pinsa.errors import HardwareError, InputError
from pinsa.station.base import SimClock

F64 = NDArray[np.float64]

#: Uniforms drawn per capture (timeout, empty, partial, burst, two markers) and per press
#: (stop, timeout, push).
_CAPTURE_DRAWS = 6
_PRESS_DRAWS = 3
#: Grey level of flour covering a marker in the IR image (bright, no pattern).
FLOUR_GREY = 235
#: A hidden marker's cover is this much larger than the black square (it hides the quiet zone).
COVER_SCALE = 1.5


@dataclass(frozen=True)
class InjectedFault:
    """One fault the injector made happen (the simulator's truth, for the episode log)."""

    time_s: float
    name: str
    detail: str


@dataclass(frozen=True)
class PressStop:
    """Where a faulted press stopped.

    Attributes:
        segment: index into (reach, press, clear) of the segment the arm stopped in.
        sample: index of the stop pose among that segment's samples.
        pressed: whether the dough was pressed before the stop.
        name: the fault (``press_stop`` or ``motion_timeout``).
    """

    segment: int
    sample: int
    pressed: bool
    name: str


class FaultInjector:
    """Draws and records the faults of one simulated station.

    Args:
        config: the rates and shapes.
        rng: the injector's own generator (spawned from the episode's).
        clock: the station clock (``now_s`` for the record; a timeout advances it).
    """

    def __init__(self, config: FaultConfig, rng: np.random.Generator, clock: SimClock) -> None:
        self.config = config
        self._whether, self._how = rng.spawn(2)
        self.clock = clock
        self.events: list[InjectedFault] = []
        # Every capture draws all its camera uniforms at once, and every press all its press
        # uniforms, whatever fires and whatever the rates: so the k-th capture meets the same
        # numbers at every rate, and a higher rate fires a superset of a lower one's faults.
        self._capture_u = np.ones(_CAPTURE_DRAWS)
        self._press_u = np.ones(_PRESS_DRAWS)

    def _now(self) -> float:
        return float(self.clock.now_s())

    def _record(self, name: str, detail: str) -> None:
        self.events.append(InjectedFault(self._now(), name, detail))

    def _fire(self, names: Sequence[str], u: F64) -> list[bool]:
        return [bool(ui < getattr(self.config, n)) for ui, n in zip(u, names, strict=True)]

    # -- camera ---------------------------------------------------------------------------------

    def capture_timeout(self, timeout_s: float) -> None:
        """Maybe time the capture out: advance the clock by ``timeout_s`` and raise.

        Raises:
            HardwareError: the injected timeout.
        """
        self._capture_u = self._whether.random(_CAPTURE_DRAWS)
        (fire,) = self._fire(("camera_timeout",), self._capture_u[:1])
        if fire:
            self.clock.advance(timeout_s)
            self._record("camera_timeout", f"no frame within {timeout_s:.1f} s")
            raise HardwareError(f"camera: no frame within {timeout_s:.1f} s (timeout)")

    def corrupt_depth(
        self, depth_m: NDArray[np.float32], sigma_m: Callable[[NDArray[np.float32]], F64]
    ) -> tuple[NDArray[np.float32], bool]:
        """Maybe empty, cut or burst the depth image.

        Args:
            depth_m: the depth the sensor reports, 0 where invalid.
            sigma_m: the sensor's depth noise at each depth (``DepthNoise.sigma_m``).

        Returns:
            The depth to report (a new array when a fault fired) and whether the frame is empty.
        """
        empty, partial, burst = self._fire(
            ("empty_frame", "partial_frame", "noise_burst"), self._capture_u[1:4]
        )
        if empty:
            self._record("empty_frame", "every depth pixel invalid, IR image black")
            return np.zeros_like(depth_m), True
        out = depth_m
        if burst:
            k = self.config.noise_burst_factor
            valid = out > 0
            noise = k * sigma_m(out) * self._how.standard_normal(out.shape)
            noisy = out + noise.astype(out.dtype)
            out = np.where(valid & (noisy > 0), noisy, 0.0).astype(out.dtype)
            self._record("noise_burst", f"depth noise x{k:g}")
        if partial:
            h, w = out.shape
            area = self.config.partial_frame_area
            aspect = math.exp(self._how.uniform(-0.7, 0.7))
            ph = min(h, max(1, round(math.sqrt(area * h * w / aspect))))
            pw = min(w, max(1, round(area * h * w / ph)))
            r0 = int(self._how.integers(0, h - ph + 1))
            c0 = int(self._how.integers(0, w - pw + 1))
            out = out.copy()
            out[r0 : r0 + ph, c0 : c0 + pw] = 0.0
            self._record(
                "partial_frame", f"rows {r0}-{r0 + ph - 1}, columns {c0}-{c0 + pw - 1} invalid"
            )
        return out, False

    def corrupt_image(
        self,
        image: NDArray[np.uint8],
        empty: bool,
        markers_px: Callable[[], Sequence[tuple[str, F64]]],
    ) -> NDArray[np.uint8]:
        """Black out an empty frame's image, and maybe cover each marker.

        Args:
            image: the IR image.
            empty: the frame is empty (``corrupt_depth``): the image goes black.
            markers_px: the board and base markers' names and (4, 2) pixel corners, computed
                only when one is hidden.
        """
        hidden = self._fire(("marker_hidden", "marker_hidden"), self._capture_u[4:6])
        if empty:
            return np.zeros_like(image)
        if not any(hidden):
            return image
        import cv2

        out = image.copy()
        for (name, corners), hide in zip(markers_px(), hidden, strict=True):
            if not hide:
                continue
            c = corners.mean(axis=0)
            cover = c + COVER_SCALE * (corners - c)
            cv2.fillConvexPoly(out, np.rint(cover).astype(np.int32), FLOUR_GREY)
            self._record("marker_hidden", f"{name} marker covered in the IR image")
        return out

    # -- robot ----------------------------------------------------------------------------------

    def press_fault(
        self, n_samples: tuple[int, int, int], free_press_samples: Callable[[], int]
    ) -> PressStop | None:
        """Maybe stop this press part-way.

        Args:
            n_samples: samples of the (reach, press, clear) segments.
            free_press_samples: how many leading samples of the press segment are above the
                dough (the hand cannot touch it there); called only for a ``press_stop``.

        Returns:
            Where the arm stops, or None for a normal press.
        """
        self._press_u = self._whether.random(_PRESS_DRAWS)
        stop, timeout = self._fire(("press_stop", "motion_timeout"), self._press_u[:2])
        n_reach, _, n_clear = n_samples
        if stop:
            # before contact: anywhere on the reach or the free part of the way down
            k = int(self._how.integers(0, n_reach + max(free_press_samples(), 0)))
            seg, idx = (0, k) if k < n_reach else (1, k - n_reach)
            return PressStop(seg, idx, pressed=False, name="press_stop")
        if timeout:
            k = int(self._how.integers(0, n_reach + n_clear))
            if k < n_reach:
                return PressStop(0, k, pressed=False, name="motion_timeout")
            return PressStop(2, k - n_reach, pressed=True, name="motion_timeout")
        return None

    def record_press_stop(self, stop: PressStop, where: str) -> None:
        """Log a press stop the robot applied."""
        self._record(stop.name, where)

    def push_dough(self, dough: Dough, roi_m: tuple[float, ...]) -> tuple[F64, str] | None:
        """Maybe slide the dough along y until it reaches ``dough_pushed_out_m`` past the ROI.

        Only y: the simulated grid is widened past the ROI in y alone (``widen_for_faults``),
        since the board marker sits just beyond the dough field in x.

        Args:
            dough: the dough grid (``h_m`` (ny, nx) heights and ``y_m`` row centres); read only
                when the push fires, never changed.
            roi_m: the perception ROI (board frame).

        Returns:
            The slid heights and a description, or None when no push (or no room for one).
        """
        (fire,) = self._fire(("dough_pushed",), self._press_u[2:3])
        self._press_u[2] = 1.0  # one push per press at most
        if not fire:
            return None
        h_m, y_m = np.asarray(dough.h_m), np.asarray(dough.y_m)
        sign = 1 if self._how.random() < 0.5 else -1
        rows = np.flatnonzero(h_m.any(axis=1))
        if rows.size == 0:
            return None
        cell = float(y_m[1] - y_m[0])
        edge = roi_m[3] if sign > 0 else roi_m[2]
        front = y_m[rows[-1]] if sign > 0 else y_m[rows[0]]
        shift = math.ceil((sign * (edge - front) + self.config.dough_pushed_out_m) / cell)
        last = rows[-1] + shift if sign > 0 else rows[0] - shift
        if shift <= 0 or not 1 <= last <= len(y_m) - 2:
            self._record("dough_pushed", "no room on the simulated grid: push skipped")
            return None
        out = np.zeros_like(h_m)
        if sign > 0:
            out[shift:] = h_m[:-shift]
        else:
            out[:-shift] = h_m[shift:]
        detail = f"dough slid {sign * shift * cell * 1000:+.0f} mm in y, past the ROI edge"
        self._record("dough_pushed", detail)
        return out, detail


def widen_for_faults(
    dough: DoughParams, faults: FaultConfig, roi_m: tuple[float, ...], board_half_y_m: float
) -> DoughParams:
    """The ``[dough]`` parameters with a grid wide enough in y for a push past the ROI.

    The default grid ends 2 cm inside the ROI, so a dough could never leave the camera's crop;
    with ``dough_pushed`` > 0 the grid is widened in y (only) to reach 1 cm beyond the pushed
    dough, as long as the board holds it. A fault-free station keeps its grid.

    Raises:
        InputError: the board is too narrow for the widened grid.
    """
    if faults.dough_pushed <= 0.0:
        return dough
    x0, x1, y0, y1 = dough.grid_extent_m
    cell = dough.cell_m
    need = max(-roi_m[2], roi_m[3]) + faults.dough_pushed_out_m + 0.01
    if max(-y0, y1) >= need:
        return dough
    half = math.ceil(need / cell - 1e-9) * cell
    if half > board_half_y_m:
        raise InputError(
            f"[faults] dough_pushed: the board (half width {board_half_y_m:.3f} m) cannot hold a "
            f"dough grid reaching {need:.3f} m; lower dough_pushed_out_m or narrow [perception] "
            "roi_m"
        )
    wide = dataclasses.replace(dough, grid_extent_m=(x0, x1, -half, half))
    wide.validate()
    return wide
