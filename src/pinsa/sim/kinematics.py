"""Inverse kinematics of the simulated arm: damped least squares on MuJoCo's site Jacobian.

The target is the TCP site's full pose: its position and the hand orientation ``rot_z(yaw)``
(site x along the fingers, z up; the hand's fingers then point down-ish by the hand's tilt).
Each iteration poses a private ``MjData`` (the scene's arm never moves while solving), takes
``mj_jacSite`` and steps ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with a position-plus-rotation
error ``e``, the step clipped and the joints clamped to their limits. A solution is accepted only
inside the joint limits and within tolerance; otherwise the caller refuses the motion.

The same chain without MuJoCo (forward kinematics in numpy, for the station file's reach and
view checks) is ``pinsa.station.arm``, which the scene writes its arm from;
``tests/station/test_arm.py`` keeps the two equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco  # pinsa.sim (imported first) has set the headless MUJOCO_GL default
import numpy as np
from numpy.typing import NDArray

from pinsa.geometry import rot_z

F64 = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class IKResult:
    """The outcome of one IK solve.

    Attributes:
        q_rad: the joint angles found (the last iterate when ``ok`` is False).
        ok: converged within tolerance and inside the joint limits.
        position_error_m: remaining TCP position error.
        rotation_error_rad: remaining TCP orientation error.
        iterations: iterations used.
    """

    q_rad: F64
    ok: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int


def hand_rotation(yaw_rad: float) -> F64:
    """The TCP site orientation that presses with the fingers along ``yaw_rad`` (about z)."""
    return rot_z(yaw_rad)


class Kinematics:
    """Forward and inverse kinematics of the arm's TCP site.

    Args:
        model: the compiled station model.
        site_id: the TCP site.
        qpos_adr: qpos addresses of the six arm joints.
        limits_rad: (6, 2) joint ranges.
    """

    def __init__(
        self, model: mujoco.MjModel, site_id: int, qpos_adr: NDArray[np.intp], limits_rad: F64
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = int(site_id)
        self.qpos_adr = np.asarray(qpos_adr)
        self.dof_adr = self.qpos_adr  # hinge joints only: qpos and dof addresses coincide
        self.lower = np.asarray(limits_rad, dtype=float)[:, 0]
        self.upper = np.asarray(limits_rad, dtype=float)[:, 1]
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def _pose(self, q: F64) -> None:
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def fk(self, q_rad: NDArray[np.floating]) -> tuple[F64, F64]:
        """TCP world position and rotation at joint angles ``q_rad``."""
        self._pose(np.asarray(q_rad, dtype=float))
        p = np.array(self.data.site_xpos[self.site_id])
        R = np.array(self.data.site_xmat[self.site_id]).reshape(3, 3)
        return p, R

    def jacobian(self, q_rad: NDArray[np.floating]) -> F64:
        """(6, 6) world-frame TCP Jacobian (linear rows first) at ``q_rad``."""
        self._pose(np.asarray(q_rad, dtype=float))
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
        return np.vstack([self._jacp[:, self.dof_adr], self._jacr[:, self.dof_adr]])

    def within_limits(self, q_rad: NDArray[np.floating], tol_rad: float = 1e-9) -> bool:
        """Whether every joint lies inside its range."""
        q = np.asarray(q_rad, dtype=float)
        return bool(np.all(q >= self.lower - tol_rad) and np.all(q <= self.upper + tol_rad))

    def solve(
        self,
        p_target: NDArray[np.floating],
        R_target: NDArray[np.floating],
        q_seed: NDArray[np.floating],
        *,
        tol_m: float = 1e-5,
        tol_rad: float = 1e-4,
        max_iter: int = 200,
        damping: float = 0.02,
        max_step_rad: float = 0.35,
        rotation_weight_m: float = 0.2,
    ) -> IKResult:
        """Joint angles that put the TCP at ``p_target`` with orientation ``R_target``.

        Args:
            p_target: world TCP position, metres.
            R_target: world TCP rotation (3x3).
            q_seed: start of the iteration (the current joints keep the arm's configuration).
            tol_m: position tolerance.
            tol_rad: orientation tolerance.
            max_iter: iteration budget.
            damping: lambda of the damped least squares (keeps steps finite near singularities).
            max_step_rad: largest joint change per iteration.
            rotation_weight_m: metres per radian when mixing orientation into the error.

        Returns:
            The result; ``ok`` is False when it did not converge or left the joint limits.
        """
        p_t = np.asarray(p_target, dtype=float)
        R_t = np.asarray(R_target, dtype=float)
        q = np.clip(np.asarray(q_seed, dtype=float).copy(), self.lower, self.upper)
        quat_t = np.empty(4)
        mujoco.mju_mat2Quat(quat_t, R_t.ravel())
        quat_c = np.empty(4)
        err_r = np.empty(3)
        lam2 = damping * damping
        w = np.array([1.0, 1.0, 1.0, rotation_weight_m, rotation_weight_m, rotation_weight_m])
        e_p = e_r = math.inf
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
            self._pose(q)
            p = self.data.site_xpos[self.site_id]
            R = self.data.site_xmat[self.site_id].reshape(3, 3)
            mujoco.mju_mat2Quat(quat_c, self.data.site_xmat[self.site_id])
            # mju_subQuat gives the rotation from current to target in the current (site) frame
            mujoco.mju_subQuat(err_r, quat_t, quat_c)
            e = np.concatenate([p_t - p, R @ err_r])
            e_p, e_r = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if e_p < tol_m and e_r < tol_rad:
                break
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
            J = np.vstack([self._jacp[:, self.dof_adr], self._jacr[:, self.dof_adr]])
            Jw = J * w[:, None]
            dq = Jw.T @ np.linalg.solve(Jw @ Jw.T + lam2 * np.eye(6), e * w)
            n = float(np.max(np.abs(dq)))
            if n > max_step_rad:
                dq *= max_step_rad / n
            q = np.clip(q + dq, self.lower, self.upper)
        ok = e_p < tol_m and e_r < tol_rad and self.within_limits(q)
        return IKResult(q, ok, e_p, e_r, it)
