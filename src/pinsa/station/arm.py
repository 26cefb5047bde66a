"""The A0509-class arm as geometry, in numpy: joint chain, solids, the hand's mount, reach.

One description of the arm that the simulated scene writes its MJCF from (``pinsa.sim.scene``)
and the station file is checked with (``pinsa.config``: the workspace within reach, the arm out
of the camera's view at Home), without MuJoCo. The chain is the scene's: J1 yaw on the base,
J2/J3 pitch at the shoulder and elbow, a spherical wrist J4 (roll about the forearm), J5 (pitch),
J6 (flange roll), link offsets ``LINK_OFFSETS_M``, zero pose straight up; the lateral offsets of
the real arm (a few cm) are left out. Every solid is a capsule (a segment swept by a ball) in its
link's frame; a cylinder of the scene is the capsule on its axis (a little larger at its ends,
which errs on the safe side for the view check).

Example:
    >>> frames = link_frames(np.zeros(6))
    >>> frames[-1][:3, 3].round(3).tolist()  # the flange, straight above the base
    [0.0, 0.0, 1.056]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pinsa.dough.hand import HandProfile
from pinsa.geometry import make_transform, rot_y, rot_z

F64 = NDArray[np.float64]

#: Link offsets of the A0509 (base to shoulder, upper arm, forearm, wrist to flange), metres.
LINK_OFFSETS_M = (0.156, 0.409, 0.367, 0.124)
#: The farthest a TCP target may lie from the base (world origin): the A0509's 0.9 m reach less
#: a margin for the hand's orientation (``pinsa.station.safety.SafetyEnvelope.reach_m``).
REACH_M = 0.85
#: The nearest a TCP target may come to the base axis, horizontally (the singularity above the
#: base and the arm's own links: ``SafetyEnvelope.min_reach_m``).
MIN_REACH_M = 0.15
#: Height of the bracket between the wrist flange and the top of the palm.
HAND_MOUNT_M = 0.05
#: Each joint's axis in its link's frame and the link's origin in the previous link's frame
#: (J1's link at the base origin); the flange lies ``LINK_OFFSETS_M[3]`` along link 6's z.
JOINT_AXES = ("z", "y", "y", "z", "y", "z")
JOINT_ORIGINS_M = (
    (0.0, 0.0, 0.0),
    (0.0, 0.0, LINK_OFFSETS_M[0]),
    (0.0, 0.0, LINK_OFFSETS_M[1]),
    (0.0, 0.0, 0.0),
    (0.0, 0.0, LINK_OFFSETS_M[2]),
    (0.0, 0.0, 0.0),
)
#: Index of the flange (the hand's body) among ``link_frames``: links 1-6 are 0-5.
FLANGE = 6


@dataclass(frozen=True)
class Solid:
    """One solid of the arm: a segment swept by a ball, in its link's frame.

    Attributes:
        link: whose frame (0-5: links 1-6, ``FLANGE``: the hand).
        a_m: one end of the segment.
        b_m: the other end.
        radius_m: the ball's radius.
        kind: ``capsule``, or ``cylinder`` where the scene draws the cylinder on the segment
            (the checks take its capsule, which holds it).
    """

    link: int
    a_m: tuple[float, float, float]
    b_m: tuple[float, float, float]
    radius_m: float
    kind: str = "capsule"


def _along_z(link: int, z0: float, z1: float, radius_m: float, kind: str = "capsule") -> Solid:
    return Solid(link, (0.0, 0.0, z0), (0.0, 0.0, z1), radius_m, kind)


def _along_y(link: int, half_m: float, radius_m: float) -> Solid:
    return Solid(link, (0.0, -half_m, 0.0), (0.0, half_m, 0.0), radius_m, "cylinder")


_O1, _O2, _O3, _O4 = LINK_OFFSETS_M
#: The arm's links and joint housings, as the scene draws them (``pinsa.sim.scene``).
LINK_SOLIDS = (
    _along_z(0, 0.0, _O1 - 0.02, 0.075, "cylinder"),  # base column
    _along_y(1, 0.07, 0.07),  # shoulder housing
    _along_z(1, 0.05, _O2 - 0.05, 0.055),  # upper arm
    _along_y(2, 0.06, 0.06),  # elbow housing
    _along_z(3, 0.05, _O3 - 0.05, 0.045),  # forearm
    _along_y(4, 0.05, 0.05),  # wrist housing
    _along_z(5, 0.05, _O4, 0.042, "cylinder"),  # wrist to flange
)
#: Radius of the bracket from the flange to the palm.
MOUNT_RADIUS_M = 0.03


@dataclass(frozen=True)
class HandMount:
    """Where the wrist flange sits relative to the TCP (middle fingertip), hand frame (u, v, z).

    Attributes:
        flange_m: flange centre in the TCP frame; the flange's tool axis points down (-z).
    """

    flange_m: tuple[float, float, float]

    def to_flange(self, p_tcp: ArrayLike) -> F64:
        """Map (..., 3) TCP-frame points into the flange frame (x = u, y = -v, z = -z)."""
        d = np.asarray(p_tcp, dtype=float) - np.asarray(self.flange_m)
        return d * np.array([1.0, -1.0, -1.0])


def hand_mount(hand: HandProfile) -> HandMount:
    """The flange position for a hand: straight above the palm centre, ``HAND_MOUNT_M`` up.

    Args:
        hand: the hand's profile (capsules and palm in the TCP frame).
    """
    c = hand.palm_corners_m.mean(axis=0)
    top = float(c[2] + hand.palm_edge_radius_m)
    return HandMount((float(c[0]), float(c[1]), top + HAND_MOUNT_M))


def _t3(p: ArrayLike) -> tuple[float, float, float]:
    a = np.asarray(p, dtype=float)
    return float(a[0]), float(a[1]), float(a[2])


def hand_solids(hand: HandProfile) -> tuple[Solid, ...]:
    """The hand's solids in the flange frame: fingers, palm, and the bracket to the flange.

    The palm (a rectangle swept by a ball) is its rim and lines across it no farther apart than
    the ball's diameter, so the capsules cover it.
    """
    mount = hand_mount(hand)
    out = [
        Solid(FLANGE, _t3(mount.to_flange(c.a_m)), _t3(mount.to_flange(c.b_m)), c.radius_m)
        for c in hand.capsules
    ]
    corners = mount.to_flange(hand.palm_corners_m)
    re = hand.palm_edge_radius_m
    n = max(2, int(np.ceil(np.linalg.norm(corners[3] - corners[0]) / (2.0 * re))) + 1)
    for t in np.linspace(0.0, 1.0, n):
        a = corners[0] + t * (corners[3] - corners[0])
        b = corners[1] + t * (corners[2] - corners[1])
        out.append(Solid(FLANGE, _t3(a), _t3(b), re))
    palm_top = mount.to_flange(
        np.array([*hand.palm_corners_m.mean(axis=0)[:2], mount.flange_m[2] - HAND_MOUNT_M])
    )
    out.append(Solid(FLANGE, (0.0, 0.0, 0.0), _t3(palm_top), MOUNT_RADIUS_M))
    return tuple(out)


def _joint_rotation(axis: str, angle_rad: float) -> F64:
    return rot_z(angle_rad) if axis == "z" else rot_y(angle_rad)


def link_frames(q_rad: ArrayLike) -> F64:
    """World poses of links 1-6 and of the flange at joint angles ``q_rad``.

    Args:
        q_rad: the six joint angles, radians.

    Returns:
        (7, 4, 4): ``T_world_link`` for links 1-6, then ``T_world_flange`` (index ``FLANGE``).
    """
    q = np.asarray(q_rad, dtype=float).reshape(6)
    out = np.empty((7, 4, 4))
    T = np.eye(4)
    for k in range(6):
        T = T @ make_transform(_joint_rotation(JOINT_AXES[k], float(q[k])), JOINT_ORIGINS_M[k])
        out[k] = T
    out[FLANGE] = T @ make_transform(np.eye(3), (0.0, 0.0, LINK_OFFSETS_M[3]))
    return out


def tcp_pose(q_rad: ArrayLike, hand: HandProfile) -> F64:
    """``T_world_tcp`` at ``q_rad``: x along the fingers, z up when pressing (the scene's site)."""
    mount = hand_mount(hand)
    # the TCP frame is the flange frame turned half a turn about x, at the fingertip
    flip = make_transform(np.diag([1.0, -1.0, -1.0]), mount.to_flange(np.zeros(3)))
    return link_frames(q_rad)[FLANGE] @ flip


def solids_world(q_rad: ArrayLike, hand: HandProfile | None = None) -> tuple[F64, F64, F64]:
    """Every solid of the arm (and the hand, if given) in the world frame at ``q_rad``.

    Returns:
        ``(a, b, radius)``: (n, 3) segment ends and (n,) radii.
    """
    solids = LINK_SOLIDS + (hand_solids(hand) if hand is not None else ())
    frames = link_frames(q_rad)
    a = np.array([frames[s.link] @ [*s.a_m, 1.0] for s in solids])[:, :3]
    b = np.array([frames[s.link] @ [*s.b_m, 1.0] for s in solids])[:, :3]
    return a, b, np.array([s.radius_m for s in solids])


def sample_spheres(a: F64, b: F64, radius_m: F64) -> tuple[F64, F64]:
    """Balls along each capsule, no farther apart than half their radius (they cover it).

    Returns:
        ``(centres, radii)``: (m, 3) and (m,).
    """
    centres, radii = [], []
    for p, q, r in zip(a, b, radius_m, strict=True):
        n = max(2, int(np.ceil(float(np.linalg.norm(q - p)) / (0.5 * r))) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        centres.append(p + t * (q - p))
        radii.append(np.full(n, r))
    return np.concatenate(centres), np.concatenate(radii)


__all__ = [
    "FLANGE",
    "HAND_MOUNT_M",
    "LINK_OFFSETS_M",
    "LINK_SOLIDS",
    "MIN_REACH_M",
    "REACH_M",
    "HandMount",
    "Solid",
    "hand_mount",
    "hand_solids",
    "link_frames",
    "sample_spheres",
    "solids_world",
    "tcp_pose",
]
