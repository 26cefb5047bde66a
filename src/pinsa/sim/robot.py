"""Simulated A0509-class arm: jerk-limited trajectories, timing profiles and the press primitive.

The arm is an ideal positioner (paper 3.2): a press is planned completely before anything moves,
then the MuJoCo arm is posed at the trajectory's key poses, the station clock advances by the
trajectory time and the dough model is pressed where the TCP really is.

Press primitive (paper 3.2): *reach* (a time-optimal, jerk-limited joint-space move with
``ruckig`` from the current pose to the approach pose above the point), *press* (a straight
vertical line down until the TCP touches the board, ruckig on the path length, inverse
kinematics at samples along it), *clear* (the same line back up). Home is a joint-space move.
Every trajectory is sampled before moving: joints inside their limits, TCP never below the board
(estimated frame, beyond the envelope's tolerance), joint speeds within the profile's limits (a
too-fast Cartesian line is slowed down by time scaling, as a controller would), and the TCP
speed within the cobot's Cartesian limit. IK failure, a joint limit or the board violated
raise ``SafetyError`` with nothing moved.

Timing profiles (``timing_profile``):

- ``measured``: the A0509's limits (J1-J3 180 deg/s, J4-J6 360 deg/s, TCP 1.0 m/s; accelerations
  and jerks are not published, the defaults reach full speed in 0.5 s), no command overhead, and
  processing charged as measured (``SimClock(processing_s=None)``).
- ``paper``: calibrated to the paper's Table 1. A least-squares fit of ``T = a N_a + b N_scans``
  over Greedy (30 presses, 30 scans, 237 s), NN-Greedy (32, 16, 183 s) and Greedy-random (40, 20,
  228 s) gives a = 3.51 s per press and b = 4.39 s per scan (``table1_fit``; Human-like, whose
  scan count the paper does not give, fits with a near-zero scan term: its short hops between
  neighbouring spine points make its presses quicker). The paper profile runs the arm at a speed
  override (``paper_speed_fraction`` of the joint limits), presses at ``paper_cartesian_speed_m_s``
  and charges a fixed settle/handshake time per motion command (``paper_motion_overhead_s``):
  with the defaults a press from Home to the middle of the workspace takes ~3.5 s, and Home +
  one frame + the fixed scan latency ``paper_scan_latency_s`` (capture and processing, charged by
  ``SimClock(processing_s=...)``) ~4.4 s. ``benchmarks/bench_station.py`` reports both; a test
  keeps them within 10 % of the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from ruckig import InputParameter, Result, Ruckig, Trajectory

from pinsa.config import RobotConfig
from pinsa.dough import Dough
from pinsa.dough.promise import PromiseAudit, audited_press
from pinsa.errors import ConfigError, InputError, SafetyError
from pinsa.geometry import apply, invert
from pinsa.names import TIMING_PROFILES
from pinsa.sim.faults import FaultInjector, PressStop
from pinsa.sim.kinematics import Kinematics, hand_rotation
from pinsa.sim.scene import SimScene
from pinsa.station.base import Robot, SimClock
from pinsa.station.layout import T_world_board_from_config
from pinsa.station.safety import SafetyEnvelope
from pinsa.types import MotionResult, PressPoint, PressResult

F64 = NDArray[np.float64]

#: Paper Table 1: (presses N_a, scans, total time s) of Greedy, NN-Greedy and Greedy-random.
TABLE1_ROWS = ((30, 30, 237.0), (32, 16, 183.0), (40, 20, 228.0))


def table1_fit() -> tuple[float, float]:
    """Least-squares ``(a, b)`` of ``T = a N_a + b N_scans`` over the paper's Table 1 rows.

    Example:
        >>> a, b = table1_fit()
        >>> round(a, 2), round(b, 2)
        (3.51, 4.39)
    """
    rows = np.array(TABLE1_ROWS, dtype=float)
    sol = np.linalg.lstsq(rows[:, :2], rows[:, 2], rcond=None)[0]
    return float(sol[0]), float(sol[1])


@dataclass(frozen=True)
class TimingProfile:
    """The limits and fixed times one timing profile runs the arm with.

    Attributes:
        name: ``paper`` or ``measured``.
        joint_speed_rad_s, joint_accel_rad_s2, joint_jerk_rad_s3: per-joint limits.
        cartesian_speed_m_s, cartesian_accel_m_s2, cartesian_jerk_m_s3: press/clear limits.
        tcp_speed_limit_m_s: the cobot's TCP speed limit, enforced on every motion.
        motion_overhead_s: fixed time charged per motion command.
        scan_latency_s: fixed processing time per scan, or ``None`` to charge it as measured.
    """

    name: str
    joint_speed_rad_s: tuple[float, ...]
    joint_accel_rad_s2: tuple[float, ...]
    joint_jerk_rad_s3: tuple[float, ...]
    cartesian_speed_m_s: float
    cartesian_accel_m_s2: float
    cartesian_jerk_m_s3: float
    tcp_speed_limit_m_s: float
    motion_overhead_s: float
    scan_latency_s: float | None


def timing_profile(cfg: RobotConfig, name: str) -> TimingProfile:
    """The named timing profile of a robot config.

    Raises:
        ConfigError: unknown profile name (the message lists the known ones).
    """
    rad = math.radians
    if name == "measured":
        return TimingProfile(
            name=name,
            joint_speed_rad_s=tuple(rad(v) for v in cfg.joint_speed_deg_s),
            joint_accel_rad_s2=tuple(rad(v) for v in cfg.joint_accel_deg_s2),
            joint_jerk_rad_s3=tuple(rad(v) for v in cfg.joint_jerk_deg_s3),
            cartesian_speed_m_s=cfg.cartesian_speed_m_s,
            cartesian_accel_m_s2=cfg.cartesian_accel_m_s2,
            cartesian_jerk_m_s3=cfg.cartesian_jerk_m_s3,
            tcp_speed_limit_m_s=cfg.cartesian_speed_m_s,
            motion_overhead_s=cfg.measured_motion_overhead_s,
            scan_latency_s=None,
        )
    if name == "paper":
        f = cfg.paper_speed_fraction
        ratio = cfg.paper_cartesian_accel_m_s2 / cfg.cartesian_accel_m_s2
        return TimingProfile(
            name=name,
            joint_speed_rad_s=tuple(rad(v) * f for v in cfg.joint_speed_deg_s),
            joint_accel_rad_s2=tuple(rad(v) * f for v in cfg.joint_accel_deg_s2),
            joint_jerk_rad_s3=tuple(rad(v) * f * f for v in cfg.joint_jerk_deg_s3),
            cartesian_speed_m_s=cfg.paper_cartesian_speed_m_s,
            cartesian_accel_m_s2=cfg.paper_cartesian_accel_m_s2,
            cartesian_jerk_m_s3=cfg.cartesian_jerk_m_s3 * ratio,
            tcp_speed_limit_m_s=cfg.cartesian_speed_m_s,
            motion_overhead_s=cfg.paper_motion_overhead_s,
            scan_latency_s=cfg.paper_scan_latency_s,
        )
    raise ConfigError(
        f"unknown timing profile {name!r}; known profiles: {', '.join(TIMING_PROFILES)}"
    )


@dataclass(frozen=True, eq=False)
class Segment:
    """One planned motion, sampled: what the arm will do and how long it takes.

    Attributes:
        name: ``reach``, ``press``, ``clear`` or ``home``.
        duration_s: motion time (without the command overhead).
        times_s: (N,) sample times from 0 to ``duration_s``.
        q_rad: (N, 6) joint angles at the samples.
        tcp_world_m: (N, 3) TCP positions at the samples.
    """

    name: str
    duration_s: float
    times_s: F64
    q_rad: F64
    tcp_world_m: F64 = field(repr=False)

    def reversed(self, name: str) -> Segment:
        """The same path run backwards (``clear`` is ``press`` reversed)."""
        return Segment(
            name,
            self.duration_s,
            self.duration_s - self.times_s[::-1],
            self.q_rad[::-1],
            self.tcp_world_m[::-1],
        )


def _ruckig(
    start: F64, goal: F64, v: tuple[float, ...], a: tuple[float, ...], j: tuple[float, ...]
) -> Trajectory:
    """A time-optimal, jerk-limited rest-to-rest trajectory (all DOFs finish together)."""
    n = len(start)
    inp = InputParameter(n)
    inp.current_position = [float(x) for x in start]
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = [float(x) for x in goal]
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = list(v)
    inp.max_acceleration = list(a)
    inp.max_jerk = list(j)
    traj = Trajectory(n)
    result = Ruckig(n).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise SafetyError(f"trajectory generation failed ({result}); nothing moved")
    return traj


class SimRobot(Robot):
    """The simulated arm: plans, checks, then poses the MuJoCo arm and presses the dough.

    Args:
        scene: the station scene (``pinsa.sim.scene.SimScene``).
        config: the ``[robot]`` section.
        profile: the timing profile.
        envelope: the safety envelope (workspace, approach height, reach).
        clock: the station clock, advanced by every motion.
        dough: the dough model (``pinsa.dough.Dough``), pressed at the TCP's true xy.
        faults: injected press faults (``pinsa.sim.faults.FaultInjector``); None: a healthy
            arm.
    """

    def __init__(
        self,
        scene: SimScene,
        config: RobotConfig,
        profile: TimingProfile,
        envelope: SafetyEnvelope,
        clock: SimClock,
        dough: Dough,
        faults: FaultInjector | None = None,
    ) -> None:
        super().__init__(envelope)
        if abs(envelope.approach_height_m - config.approach_height_m) > 1e-12:
            raise ConfigError(
                "[robot] approach_height_m differs from the safety envelope's approach height"
            )
        self.scene = scene
        self.config = config
        self.profile = profile
        self.clock = clock
        self.dough = dough
        self.faults = faults
        self.kin = Kinematics(
            scene.model, scene.tcp_site_id, scene.qpos_adr, scene.joint_limits_rad
        )
        self.q_home = np.radians(np.asarray(config.home_joints_deg, dtype=float))
        if not self.kin.within_limits(self.q_home):
            raise ConfigError("[robot] home_joints_deg lies outside joint_limits_deg")
        self.last_plan: tuple[Segment, ...] = ()
        #: Where the last press really touched the board (true board frame) and its yaw there.
        self.last_contact_xy_m: tuple[float, float] | None = None
        self.last_contact_yaw_rad: float | None = None
        self.presses_done = 0
        #: what the planner's model promised for each press (``pinsa.dough.promise``); None: off
        self.audit: PromiseAudit | None = None
        scene.set_joints(self.q_home)

    # -- lifecycle ------------------------------------------------------------------------------

    def _connect(self) -> None:
        """Nothing to open in the simulator."""

    def _close(self) -> None:
        """Nothing to release in the simulator."""

    @property
    def at_home(self) -> bool:
        """Whether the arm is at Home (within a micro-radian)."""
        return bool(np.allclose(self.scene.joints_rad, self.q_home, atol=1e-6, rtol=0.0))

    @property
    def joints_rad(self) -> F64:
        """The arm's joint angles now."""
        return self.scene.joints_rad

    def tcp_world(self) -> tuple[F64, F64]:
        """The TCP's world position and orientation now."""
        return self.scene.tcp_world()

    # -- planning -------------------------------------------------------------------------------

    def _ik(self, p_world: F64, yaw_world_rad: float, seed: F64, what: str) -> F64:
        res = self.kin.solve(p_world, hand_rotation(yaw_world_rad), seed)
        if not res.ok:
            # A second start from Home gets the arm out of a poor local configuration.
            alt = self.kin.solve(p_world, hand_rotation(yaw_world_rad), self.q_home)
            if alt.ok:
                return alt.q_rad
            raise SafetyError(
                f"{what}: no joint solution inside the joint limits for TCP "
                f"({p_world[0]:.3f}, {p_world[1]:.3f}, {p_world[2]:.3f}) m world, yaw "
                f"{math.degrees(yaw_world_rad):.0f} deg (residual {res.position_error_m * 1e3:.1f}"
                " mm); out of the arm's reach, nothing moved"
            )
        return res.q_rad

    def _tcp_path(self, q: F64) -> F64:
        return np.array([self.kin.fk(qk)[0] for qk in q])

    def _joint_segment(self, name: str, q0: F64, q1: F64) -> Segment:
        """A joint-space move, slowed uniformly if the TCP would exceed its speed limit."""
        p = self.profile
        if np.allclose(q0, q1, atol=1e-12):
            z = np.zeros(1)
            return Segment(name, 0.0, z, q0[None, :].copy(), self.kin.fk(q0)[0][None, :])
        traj = _ruckig(q0, q1, p.joint_speed_rad_s, p.joint_accel_rad_s2, p.joint_jerk_rad_s3)
        T = float(traj.duration)
        n = max(self.config.path_samples, 2)
        t = np.linspace(0.0, T, n)
        q = np.array([traj.at_time(float(tk))[0] for tk in t])
        qd = np.array([traj.at_time(float(tk))[1] for tk in t])
        tcp = self._tcp_path(q)
        # TCP speed = |J_v qdot| at the samples; a uniform time scale k divides it by k.
        v_tcp = max(
            float(np.linalg.norm(self.kin.jacobian(qk)[:3] @ qdk))
            for qk, qdk in zip(q, qd, strict=True)
        )
        k = max(1.0, v_tcp / p.tcp_speed_limit_m_s)
        return Segment(name, T * k, t * k, q, tcp)

    def _line_segment(self, name: str, q0: F64, p0: F64, p1: F64, yaw_world_rad: float) -> Segment:
        """A straight TCP line from the pose ``q0`` (at ``p0``) to ``p1``, orientation fixed."""
        p = self.profile
        length = float(np.linalg.norm(p1 - p0))
        traj = _ruckig(
            np.zeros(1),
            np.array([length]),
            (p.cartesian_speed_m_s,),
            (p.cartesian_accel_m_s2,),
            (p.cartesian_jerk_m_s3,),
        )
        T = float(traj.duration)
        n = max(self.config.path_samples, 2)
        t = np.linspace(0.0, T, n)
        s = np.array([traj.at_time(float(tk))[0][0] for tk in t])
        pts = p0[None, :] + (s / max(length, 1e-12))[:, None] * (p1 - p0)[None, :]
        q = np.empty((n, 6))
        seed = q0
        for k, pk in enumerate(pts):
            seed = self._ik(pk, yaw_world_rad, seed, f"{name} line")
            q[k] = seed
        # Joint speeds along the line (finite differences); slow down uniformly if any is over.
        dq = np.abs(np.diff(q, axis=0)) / np.maximum(np.diff(t), 1e-12)[:, None]
        ratio = float(np.max(dq / np.asarray(p.joint_speed_rad_s)[None, :]))
        scale = max(1.0, ratio)
        return Segment(name, T * scale, t * scale, q, pts)

    def _check_segment(self, seg: Segment) -> None:
        """Refuse a segment that leaves the joint limits or takes the TCP below the board."""
        for q in seg.q_rad:
            if not self.kin.within_limits(q):
                raise SafetyError(
                    f"{seg.name}: the motion would leave the joint limits; nothing moved"
                )
        # The calibrated board frame; before the first calibration (the first move Home) the
        # station file's layout, never the simulator's truth.
        T_world_board = self.T_world_board
        if T_world_board is None:
            T_world_board = T_world_board_from_config(self.scene.cfg.board)
        z = apply(invert(T_world_board), seg.tcp_world_m)[:, 2]
        if float(z.min()) < -self.envelope.below_board_tol_m:
            raise SafetyError(
                f"{seg.name}: the TCP would go {-z.min() * 1e3:.1f} mm below the board; "
                "nothing moved"
            )

    def plan_press(
        self, approach_world: F64, bottom_world: F64, yaw_world_rad: float
    ) -> tuple[Segment, Segment, Segment]:
        """Plan and check reach, press and clear from the current pose (moves nothing).

        Raises:
            SafetyError: no IK solution, a joint limit or the board would be violated.
        """
        q_now = self.scene.joints_rad
        q_app = self._ik(approach_world, yaw_world_rad, q_now, "reach")
        reach = self._joint_segment("reach", q_now, q_app)
        press = self._line_segment("press", q_app, approach_world, bottom_world, yaw_world_rad)
        clear = press.reversed("clear")
        for seg in (reach, press, clear):
            self._check_segment(seg)
        return reach, press, clear

    def _duration(self, segments: tuple[Segment, ...]) -> float:
        moving = [s for s in segments if s.duration_s > 0]
        return sum(s.duration_s for s in moving) + self.profile.motion_overhead_s * len(moving)

    # -- motion ---------------------------------------------------------------------------------

    def _press(
        self,
        point: PressPoint,
        approach_world: np.ndarray,
        bottom_world: np.ndarray,
        yaw_world_rad: float,
    ) -> PressResult:
        segments = self.plan_press(
            np.asarray(approach_world, dtype=float),
            np.asarray(bottom_world, dtype=float),
            yaw_world_rad,
        )
        _reach, press, clear = segments
        duration = self._duration(segments)
        # The dough feels where the TCP really is at the bottom, through the TRUE board pose, so
        # a calibration error moves the press on the dough.
        p_tcp, R_tcp = self.kin.fk(press.q_rad[-1])
        T_board_world = invert(self.scene.T_world_board)
        xy = apply(T_board_world, p_tcp)[:2]
        x_board = T_board_world[:3, :3] @ R_tcp[:, 0]
        yaw_board = math.atan2(float(x_board[1]), float(x_board[0]))
        stop = None
        if self.faults is not None:
            n = (len(_reach.times_s), len(press.times_s), len(clear.times_s))
            stop = self.faults.press_fault(n, lambda: self._free_samples(press))
            if stop is not None and not stop.pressed:
                return self._stop(point, segments, stop)
        try:
            audited_press(self.dough, (float(xy[0]), float(xy[1])), yaw_board, self.audit)
        except InputError as exc:
            # The simulated grid cannot hold where this press would push the dough: a limit of
            # the simulation, reported as a failed press with nothing moved.
            return PressResult(point=point, ok=False, duration_s=0.0, message=f"sim: {exc}")
        self.last_contact_xy_m = (float(xy[0]), float(xy[1]))
        self.last_contact_yaw_rad = yaw_board
        self.presses_done += 1
        if stop is not None:  # stopped on the way up: the dough was pressed
            self.scene.write_heights(self.dough.h_m)
            return self._stop(point, segments, stop)
        if self.faults is not None:
            pushed = self.faults.push_dough(self.dough, self.scene.cfg.perception.roi_m)
            if pushed is not None:
                self.dough.h_m[...] = pushed[0]
        # Everything checked and the dough pressed: move the arm through its key poses.
        self.scene.set_joints(press.q_rad[-1])
        self.scene.write_heights(self.dough.h_m)
        self.scene.set_joints(clear.q_rad[-1])
        self.clock.advance(duration)
        self.last_plan = segments
        return PressResult(point=point, ok=True, duration_s=duration)

    def _free_samples(self, press: Segment) -> int:
        """Leading samples of the way down where the TCP is above the whole dough (no contact).

        The TCP (middle fingertip) is the hand's lowest point, so above the dough's top nothing
        of the hand touches it.
        """
        z = apply(invert(self.scene.T_world_board), press.tcp_world_m)[:, 2]
        top = float(self.dough.height_m()) + 0.002
        below = np.flatnonzero(z <= top)
        return int(below[0]) if below.size else len(z)

    def _stop(
        self, point: PressPoint, segments: tuple[Segment, Segment, Segment], stop: PressStop
    ) -> PressResult:
        """Apply an injected stop: the arm halts at a sample of its checked path, time passes."""
        seg = segments[stop.segment]
        t_in = float(seg.times_s[stop.sample])
        done = segments[: stop.segment]
        duration = (
            sum(s.duration_s for s in done)
            + t_in
            + self.profile.motion_overhead_s * (stop.segment + 1)
        )
        q = seg.q_rad[stop.sample]
        self.scene.set_joints(q)
        self.clock.advance(duration)
        self.last_plan = (*done, seg)
        z_mm = 1000 * float(apply(invert(self.scene.T_world_board), self.kin.fk(q)[0])[2])
        share = 100 * t_in / seg.duration_s if seg.duration_s > 0 else 0.0
        what = "protective stop" if stop.name == "press_stop" else "motion timeout"
        dough = "the press had reached the board" if stop.pressed else "before contact"
        message = (
            f"{what} during {seg.name} ({share:.0f} %): arm stopped {z_mm:.0f} mm above the "
            f"board, {dough}"
        )
        assert self.faults is not None
        self.faults.record_press_stop(
            stop,
            f"{seg.name} at {share:.0f} %; dough {'pressed' if stop.pressed else 'not pressed'}",
        )
        return PressResult(point=point, ok=False, duration_s=duration, message=message)

    def plan_home(self) -> Segment:
        """Plan and check the joint move to Home (moves nothing)."""
        seg = self._joint_segment("home", self.scene.joints_rad, self.q_home)
        self._check_segment(seg)
        return seg

    def _home(self) -> MotionResult:
        seg = self.plan_home()
        duration = self._duration((seg,))
        self.scene.set_joints(self.q_home)
        self.clock.advance(duration)
        self.last_plan = (seg,)
        return MotionResult(ok=True, duration_s=duration)

    def pose_at(self, q_rad: NDArray[np.floating]) -> None:
        """Put the arm at ``q_rad`` without motion or time (pictures, occlusion checks).

        Raises:
            SafetyError: the pose lies outside the joint limits.
        """
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)) or not self.kin.within_limits(q):
            raise SafetyError("pose_at: joints must be 6 finite values inside the limits")
        self.scene.set_joints(q)
