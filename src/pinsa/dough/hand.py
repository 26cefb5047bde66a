"""The hand end-effector: capsule geometry and the height profile of its lower surface.

The press model (``pinsa.dough.heightfield``) only needs the lower surface ``S(u, v)`` of the
hand: the
height above the board of the hand's underside when the TCP (the middle fingertip, its lowest
point) touches the board. Hand coordinates: ``u`` along the fingers (forward, the press yaw
direction), ``v`` lateral towards the thumb (a right hand, palm down, has its thumb on the left),
``z`` up; the TCP is the origin.

The hand is modelled as it lies flat (underside on ``z = 0``): five finger capsules fanned out
from the knuckle line plus a palm that is a rectangle swept by a ball (a rounded slab). It is then
pitched by ``tilt_deg`` about the ``v`` axis so that the fingertips go down and the palm comes up,
and shifted so that its lowest point is the origin. Capsule envelopes are exact up to the sampling
of each axis (spheres every ``res_m / 2``); the palm's bottom face is a plane.

Example:
    >>> prof = hand_profile(HandParams())
    >>> round(prof.height_m(0.0, 0.0), 6)
    0.0
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pinsa.geometry import rot_y

Array = NDArray[np.float64]

FINGER_NAMES = ("thumb", "index", "middle", "ring", "little")
#: The farthest any part of the hand may lie from its middle fingertip (the TCP): a human hand
#: spans ~0.2 m, and the board's working area is 0.4 m across.
MAX_HAND_EXTENT_M = 0.3


@dataclass(frozen=True)
class Capsule:
    """A segment swept by a ball, in the TCP frame (u, v, z), metres."""

    a_m: tuple[float, float, float]
    b_m: tuple[float, float, float]
    radius_m: float


@dataclass(frozen=True)
class HandParams:
    """The ``[hand]`` section of the station file: the hand as built, lying flat, and its tilt.

    Flat-hand frame (see the module docstring): origin at the middle knuckle, ``u`` along the
    fingers, ``v`` towards the thumb. Fingers are listed thumb, index, middle, ring, little.

    Attributes:
        tilt_deg: pitch of the hand, fingertips down and palm up.
        finger_base_u_m: u of each knuckle (thumb: its base joint).
        finger_base_v_m: v of each knuckle.
        finger_length_m: knuckle to fingertip.
        finger_angle_deg: direction of each finger from +u, towards +v positive (spread fingers
            fan out).
        finger_radius_m: half the thickness of each finger.
        palm_u_m: (back, front) of the palm in u.
        palm_v_m: (right, left) of the palm in v.
        palm_edge_radius_m: rounding of the palm's rim.
    """

    tilt_deg: float = 25.0
    finger_base_u_m: tuple[float, ...] = (-0.075, -0.002, 0.0, -0.004, -0.012)
    finger_base_v_m: tuple[float, ...] = (0.030, 0.022, 0.0, -0.020, -0.038)
    finger_length_m: tuple[float, ...] = (0.060, 0.072, 0.080, 0.075, 0.060)
    finger_angle_deg: tuple[float, ...] = (55.0, 8.0, 0.0, -8.0, -18.0)
    finger_radius_m: tuple[float, ...] = (0.0105, 0.009, 0.009, 0.0085, 0.0075)
    palm_u_m: tuple[float, float] = (-0.100, 0.0)
    palm_v_m: tuple[float, float] = (-0.045, 0.035)
    palm_edge_radius_m: float = 0.008

    def validate(self) -> None:
        """Check the hand can be built and presses with its middle fingertip.

        Raises:
            ValueError: naming the offending field and what is allowed.
        """
        if not (5.0 <= self.tilt_deg <= 45.0):
            raise ValueError("tilt_deg must be between 5 and 45 degrees")
        for name in (
            "finger_base_u_m",
            "finger_base_v_m",
            "finger_length_m",
            "finger_angle_deg",
            "finger_radius_m",
        ):
            if len(getattr(self, name)) != len(FINGER_NAMES):
                raise ValueError(
                    f"{name} needs {len(FINGER_NAMES)} values ({', '.join(FINGER_NAMES)})"
                )
        # the profile is rasterised over the hand's extent: a size without bound is a grid
        # without bound (a palm 1e9 times too long asked for 596 GiB)
        for name in (
            "finger_base_u_m",
            "finger_base_v_m",
            "finger_length_m",
            "finger_radius_m",
            "palm_u_m",
            "palm_v_m",
            "palm_edge_radius_m",
        ):
            values = getattr(self, name)
            values = values if isinstance(values, tuple | list) else (values,)
            if not all(math.isfinite(v) and abs(v) <= MAX_HAND_EXTENT_M for v in values):
                raise ValueError(
                    f"{name} {tuple(values)}: every size must be finite and within "
                    f"{MAX_HAND_EXTENT_M} m of the fingertip (a hand, not a board)"
                )
        if min(self.finger_radius_m) <= 0 or any(
            ln <= 2 * r for ln, r in zip(self.finger_length_m, self.finger_radius_m, strict=True)
        ):
            raise ValueError("fingers need radius > 0 and length > 2 * radius")
        if not (self.palm_u_m[0] < self.palm_u_m[1] and self.palm_v_m[0] < self.palm_v_m[1]):
            raise ValueError("palm_u_m and palm_v_m must be (low, high) with low < high")
        pe = self.palm_edge_radius_m
        if pe <= 0 or 2 * pe >= min(
            self.palm_u_m[1] - self.palm_u_m[0], self.palm_v_m[1] - self.palm_v_m[0]
        ):
            raise ValueError("palm_edge_radius_m must be > 0 and under half the palm's size")
        hand_profile(self)  # raises if the TCP is not the lowest point

    def flat_capsules(self) -> list[Capsule]:
        """Finger capsules and the palm's four rim capsules, hand lying flat (before tilt/shift)."""
        caps = []
        for u0, v0, length, ang, r in zip(
            self.finger_base_u_m,
            self.finger_base_v_m,
            self.finger_length_m,
            self.finger_angle_deg,
            self.finger_radius_m,
            strict=True,
        ):
            d = (math.cos(math.radians(ang)), math.sin(math.radians(ang)))
            # The capsule's far cap ends at the fingertip, so its axis stops one radius short.
            ax = length - r
            caps.append(Capsule((u0, v0, r), (u0 + ax * d[0], v0 + ax * d[1], r), r))
        for a, b in self._palm_rim_segments():
            re = self.palm_edge_radius_m
            caps.append(Capsule((a[0], a[1], re), (b[0], b[1], re), re))
        return caps

    def _palm_rim_segments(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        re = self.palm_edge_radius_m
        u0, u1 = self.palm_u_m[0] + re, self.palm_u_m[1] - re
        v0, v1 = self.palm_v_m[0] + re, self.palm_v_m[1] - re
        return [
            ((u0, v0), (u1, v0)),
            ((u1, v0), (u1, v1)),
            ((u1, v1), (u0, v1)),
            ((u0, v1), (u0, v0)),
        ]


@dataclass(frozen=True, eq=False)
class HandProfile:
    """The lower surface ``S(u, v)`` of the pressing hand, relative to the TCP.

    Attributes:
        s_m: (nu, nv) heights of the hand's underside above the TCP; ``inf`` where there is no
            hand. Row ``k`` is ``u = u0_m + k * res_m``, column ``l`` is ``v = v0_m + l * res_m``.
            The border rows and columns are ``inf`` so that clipped look-ups miss the hand.
        u0_m, v0_m: coordinates of ``s_m[0, 0]``.
        res_m: grid step.
        capsules: the hand's solid parts in the TCP frame (tilted and shifted), for drawing it.
        palm_corners_m: (4, 3) corners of the palm's inner rectangle in the TCP frame; the palm is
            this rectangle swept by a ball of ``palm_edge_radius_m``.
        palm_edge_radius_m: see ``palm_corners_m``.
    """

    s_m: Array
    u0_m: float
    v0_m: float
    res_m: float
    capsules: tuple[Capsule, ...]
    palm_corners_m: Array
    palm_edge_radius_m: float

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(umin, umax, vmin, vmax) of the profile grid."""
        nu, nv = self.s_m.shape
        return (
            self.u0_m,
            self.u0_m + (nu - 1) * self.res_m,
            self.v0_m,
            self.v0_m + (nv - 1) * self.res_m,
        )

    def lookup(self, u_m: Array, v_m: Array) -> Array:
        """``S`` at hand coordinates (nearest grid node); ``inf`` off the hand."""
        nu, nv = self.s_m.shape
        k = np.rint((u_m - self.u0_m) * (1.0 / self.res_m)).astype(np.intp)
        lcol = np.rint((v_m - self.v0_m) * (1.0 / self.res_m)).astype(np.intp)
        np.clip(k, 0, nu - 1, out=k)
        np.clip(lcol, 0, nv - 1, out=lcol)
        return self.s_m[k, lcol]

    def height_m(self, u_m: float, v_m: float) -> float:
        """``S`` at one point (nearest grid node)."""
        return float(self.lookup(np.array([u_m]), np.array([v_m]))[0])


def _t3(a: Array) -> tuple[float, float, float]:
    return float(a[0]), float(a[1]), float(a[2])


def _capsule_envelope(
    cap: Capsule, uu: Array, vv: Array, step_m: float
) -> tuple[slice, slice, Array]:
    """Lowest z of a capsule above each node of the (uu, vv) grid within its footprint box."""
    a = np.asarray(cap.a_m)
    b = np.asarray(cap.b_m)
    r = cap.radius_m
    u = uu[:, 0]
    v = vv[0, :]
    lo_u, hi_u = min(a[0], b[0]) - r, max(a[0], b[0]) + r
    lo_v, hi_v = min(a[1], b[1]) - r, max(a[1], b[1]) + r
    iu = slice(int(np.searchsorted(u, lo_u)), int(np.searchsorted(u, hi_u, side="right")))
    iv = slice(int(np.searchsorted(v, lo_v)), int(np.searchsorted(v, hi_v, side="right")))
    U = uu[iu, iv][..., None]
    V = vv[iu, iv][..., None]
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / step_m) + 1)
    t = np.linspace(0.0, 1.0, n)
    cu, cv, cz = (a[k] + t * (b[k] - a[k]) for k in range(3))
    d2 = (U - cu) ** 2 + (V - cv) ** 2
    z = np.where(d2 < r * r, cz - np.sqrt(np.maximum(r * r - d2, 0.0)), np.inf)
    return iu, iv, z.min(axis=-1)


#: Sampling step of the profile grid.
PROFILE_RES_M = 0.001


@functools.lru_cache(maxsize=16)
def hand_profile(geom: HandParams, res_m: float = PROFILE_RES_M) -> HandProfile:
    """Build the lower-surface profile of the tilted hand (cached per geometry).

    Args:
        geom: the hand as built.
        res_m: sampling step of the profile grid.

    Returns:
        The profile with the TCP (lowest point, on the middle fingertip) at the origin.

    Raises:
        ValueError: the lowest point of the tilted hand is not on the middle fingertip.
    """
    R = rot_y(math.radians(geom.tilt_deg))  # +u goes down, the palm (u < 0) comes up
    caps = [
        Capsule(_t3(R @ np.asarray(c.a_m)), _t3(R @ np.asarray(c.b_m)), c.radius_m)
        for c in geom.flat_capsules()
    ]
    re = geom.palm_edge_radius_m
    pu0, pu1 = geom.palm_u_m[0] + re, geom.palm_u_m[1] - re
    pv0, pv1 = geom.palm_v_m[0] + re, geom.palm_v_m[1] - re
    corners = np.array([[pu0, pv0, re], [pu1, pv0, re], [pu1, pv1, re], [pu0, pv1, re]]) @ R.T

    pts = np.concatenate([np.array([c.a_m, c.b_m]) for c in caps])
    rmax = max(c.radius_m for c in caps)
    res = res_m
    umin, umax = pts[:, 0].min() - rmax - 2 * res, pts[:, 0].max() + rmax + 2 * res
    vmin, vmax = pts[:, 1].min() - rmax - 2 * res, pts[:, 1].max() + rmax + 2 * res
    u = np.arange(math.floor(umin / res), math.ceil(umax / res) + 1) * res
    v = np.arange(math.floor(vmin / res), math.ceil(vmax / res) + 1) * res
    uu, vv = np.meshgrid(u, v, indexing="ij")
    s = np.full(uu.shape, np.inf)
    for cap in caps:
        iu, iv, z = _capsule_envelope(cap, uu, vv, res / 2)
        np.minimum(s[iu, iv], z, out=s[iu, iv])
    # Palm bottom face: the inner rectangle's plane, one edge radius below along its normal. Its
    # vertical projection is the rectangle projected (a rectangle again: the pitch is about v).
    n = R @ np.array([0.0, 0.0, 1.0])
    face = corners - re * n
    inside = (
        (uu >= face[:, 0].min())
        & (uu <= face[:, 0].max())
        & (vv >= face[:, 1].min())
        & (vv <= face[:, 1].max())
    )
    p0 = face[0]
    # plane n . (p - p0) = 0  ->  z = p0z - (n_u (u - p0u) + n_v (v - p0v)) / n_z
    zplane = p0[2] - (n[0] * (uu - p0[0]) + n[1] * (vv - p0[1])) / n[2]
    s = np.where(inside, np.minimum(s, zplane), s)

    k, lcol = np.unravel_index(int(np.argmin(s)), s.shape)
    s_min = float(s[k, lcol])
    tcp = np.array([u[k], v[lcol], s_min])
    mid = caps[FINGER_NAMES.index("middle")]
    mid_tip = np.asarray(mid.b_m)
    if np.hypot(tcp[0] - mid_tip[0], tcp[1] - mid_tip[1]) > mid.radius_m + res:
        raise ValueError(
            f"hand geometry: the lowest point of the tilted hand ({tcp[0]:.3f}, {tcp[1]:.3f}) m is "
            "not on the middle fingertip (the TCP); lengthen the middle finger or increase "
            "tilt_deg"
        )
    s = s - s_min
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = np.inf
    shifted = tuple(
        Capsule(_t3(np.asarray(c.a_m) - tcp), _t3(np.asarray(c.b_m) - tcp), c.radius_m)
        for c in caps
    )
    s.setflags(write=False)
    return HandProfile(
        s_m=s,
        u0_m=float(u[0] - tcp[0]),
        v0_m=float(v[0] - tcp[1]),
        res_m=res,
        capsules=shifted,
        palm_corners_m=corners - tcp,
        palm_edge_radius_m=re,
    )
