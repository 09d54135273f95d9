"""The damped-least-squares solver of one pose (lecture §1, eq. 2 made safe), shared by every
IK in the project (single poses, branch following, Cartesian knots).

Levenberg–Marquardt with Sugihara's damping λ = ½‖e‖² + λ̄, backtracking on the cost, joint
limits by projection: ``Δq = (Jᵀ J + λ I)⁻¹ Jᵀ e`` — the pseudo-inverse of eq. 2 made safe near
singularities; for a redundant arm (dof > task rows) it is the damped minimum-norm step. The
orientation rows use the exact derivative of log3 (``Jlog3``), so the Newton direction is
exact for rotations too.

Only the rows of the task mask are solved (the planar arm: x, y; the SCARA: x, y, z and yaw).
Kinematics come from the robot model (``RobotModel._fk_jac``: Pinocchio, continuous joints
and planning groups handled there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from solvers.kinematics.so3 import jlog3_many, log3_many

POSITION_TOL = 1e-10  # m
ORIENTATION_TOL = 1e-10  # rad


@dataclass(frozen=True)
class IkSolution:
    """One IK result.

    q : ndarray (dof,); label : branch label; position_error (m), orientation_error (rad):
    norms of the masked pose error at q; converged : both below tolerance.
    """

    q: np.ndarray
    label: str
    position_error: float
    orientation_error: float
    converged: bool
    iterations: int = 0

    @property
    def residual(self) -> float:
        """sqrt(position_error² + orientation_error²) (m and rad mixed, 1 rad ≙ 1 m)."""
        return math.hypot(self.position_error, self.orientation_error)


class DlsSolver:
    """Scratch state for repeated solves on one robot/frame (one Pinocchio Data)."""

    def __init__(self, robot, frame: str | None, pos_tol: float, rot_tol: float,
                 mask=None) -> None:
        self.robot = robot
        self.data = robot.pin_model.createData()
        self.fid = robot.frame_id(frame)
        self.mask = np.array(robot.task_mask if mask is None else mask, dtype=int)
        self.pos_rows = self.mask[self.mask < 3]
        self.rot_rows = self.mask[self.mask >= 3]
        self.lower = robot.lower
        self.upper = robot.upper
        self.pos_tol = pos_tol
        self.rot_tol = rot_tol
        self.dof = robot.dof

    def error(self, q, target):
        """Masked error vector and its (position, orientation) norms, plus the Jacobian."""
        p, r_now, jac = self.robot._fk_jac(self.data, q, self.fid)
        p_t, r_t = target
        e = np.empty(6)
        e[:3] = p_t - p
        err_rot = r_t @ r_now.T
        e[3:] = pin.log3(err_rot)
        if self.rot_rows.size:
            # d/dq log3(R_t Rᵀ) = -Jlog3(R_t Rᵀ) J_ω  (exact Newton direction for rotations)
            jac[3:] = pin.Jlog3(err_rot) @ jac[3:]
        em = e[self.mask]
        pos = float(np.linalg.norm(e[self.pos_rows])) if self.pos_rows.size else 0.0
        rot = float(np.linalg.norm(e[self.rot_rows])) if self.rot_rows.size else 0.0
        return em, pos, rot, jac[self.mask]

    def value(self, q, target):
        p, rot = self.robot._fk(self.data, q, self.fid)
        e = np.empty(6)
        e[:3] = target[0] - p
        e[3:] = pin.log3(target[1] @ rot.T)
        pos = float(np.linalg.norm(e[self.pos_rows])) if self.pos_rows.size else 0.0
        rot = float(np.linalg.norm(e[self.rot_rows])) if self.rot_rows.size else 0.0
        return pos, rot

    def solve(self, seed, target, max_iter: int = 60, max_step: float = 0.5,
              damping: float = 1e-9, label: bool = True) -> IkSolution:
        q = np.clip(np.asarray(seed, dtype=float), self.lower, self.upper)
        eye = np.eye(self.dof)
        e, pos, rot, jac = self.error(q, target)
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 - it is reported
            if pos <= self.pos_tol and rot <= self.rot_tol:
                break
            cost = float(e @ e)
            lam = 0.5 * cost + damping
            dq = np.linalg.solve(jac.T @ jac + lam * eye, jac.T @ e)
            big = float(np.max(np.abs(dq)))
            if big > max_step:
                dq *= max_step / big
            accepted = False
            for _ in range(8):  # backtracking on the cost
                q_new = np.clip(q + dq, self.lower, self.upper)
                e_new, pos_new, rot_new, jac_new = self.error(q_new, target)
                if float(e_new @ e_new) < cost or (pos_new <= self.pos_tol
                                                    and rot_new <= self.rot_tol):
                    accepted = True
                    break
                dq *= 0.5
            if not accepted:
                break  # stationary point (local minimum of the error, or a joint limit)
            step = float(np.max(np.abs(q_new - q)))
            q, e, pos, rot, jac = q_new, e_new, pos_new, rot_new, jac_new
            if step < 1e-15:
                break
        converged = pos <= self.pos_tol and rot <= self.rot_tol
        name = self.robot.branch_label(q) if label and self.robot.branch_indicators else ""
        return IkSolution(q, name, pos, rot, converged, it)


def refine(robot, q, pose, frame: str | None = None, mask=None, iterations: int = 60,
           damping: float = 1e-9, tol: float = POSITION_TOL) -> IkSolution:
    """A few damped steps on the task error from ``q`` (no multi-start, no branch label).

    ``pose``: (position (3,), rotation (3, 3)); ``mask``: task rows (default the robot's);
    ``tol``: on both the position (m) and the orientation (rad) error norms.
    """
    solver = DlsSolver(robot, frame, tol, tol, mask)
    return solver.solve(np.asarray(q, dtype=float), pose, max_iter=iterations, damping=damping,
                        label=False)


# ====================================================================== many poses at once
def _errors_many(robot, q, p_t, r_t, frame, mask, pos_rows, rot_rows):
    """Masked errors (k, r), position / orientation norms (k,), masked Jacobians (k, r, dof)."""
    p, rot, jac = robot.fk_jacobians(q, frame)
    e = np.empty((len(q), 6))
    e[:, :3] = p_t - p
    err_rot = r_t @ np.transpose(rot, (0, 2, 1))
    e[:, 3:] = log3_many(err_rot)
    if rot_rows.size:
        jac[:, 3:] = jlog3_many(e[:, 3:]) @ jac[:, 3:]
    pos = np.linalg.norm(e[:, pos_rows], axis=1) if pos_rows.size else np.zeros(len(q))
    ang = np.linalg.norm(e[:, rot_rows], axis=1) if rot_rows.size else np.zeros(len(q))
    return e[:, mask], pos, ang, jac[:, mask]


def refine_many(robot, q0, positions, rotations, frame: str | None = None, mask=None,
                iterations: int = 60, damping: float = 1e-9, tol: float = POSITION_TOL,
                max_step: float = 0.5):
    """:func:`refine` for m poses at once, vectorised over the samples.

    Row i is solved from ``q0[i]`` towards (``positions[i]``, ``rotations[i]``) by the same
    iteration as :meth:`DlsSolver.solve` (Sugihara damping, step clipped to ``max_step`` rad or
    m, projection on the limits, up to 8 halvings while the cost does not decrease), with
    :meth:`RobotModel.fk_jacobians` for the kinematics; a row stops when it converges or
    stalls.

    Returns
    -------
    q (m, dof), position errors (m,) in m, orientation errors (m,) in rad, converged (m,) bool
    """
    q = np.clip(np.array(q0, dtype=float, ndmin=2), robot.lower, robot.upper)
    p_t = np.asarray(positions, dtype=float).reshape(-1, 3)
    r_t = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    if not len(q) == len(p_t) == len(r_t):
        raise ValueError(f"{len(q)} seeds for {len(p_t)} positions and {len(r_t)} rotations")
    mask = np.array(robot.task_mask if mask is None else mask, dtype=int)
    pos_rows, rot_rows = mask[mask < 3], mask[mask >= 3]
    eye = np.eye(robot.dof)
    e, pos, ang, jac = _errors_many(robot, q, p_t, r_t, frame, mask, pos_rows, rot_rows)
    active = ~((pos <= tol) & (ang <= tol))
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        ei, ji = e[idx], jac[idx]
        cost = np.einsum("ki,ki->k", ei, ei)
        jt = np.transpose(ji, (0, 2, 1))
        lhs = jt @ ji + (0.5 * cost + damping)[:, None, None] * eye
        dq = np.linalg.solve(lhs, (jt @ ei[:, :, None]))[:, :, 0]
        big = np.max(np.abs(dq), axis=1)
        dq *= np.where(big > max_step, max_step / np.maximum(big, 1e-300), 1.0)[:, None]
        pending = np.arange(idx.size)
        for _ in range(8):  # backtracking on the cost, for the rows not yet accepted
            rows = idx[pending]
            q_new = np.clip(q[rows] + dq[pending], robot.lower, robot.upper)
            e_n, pos_n, ang_n, jac_n = _errors_many(robot, q_new, p_t[rows], r_t[rows], frame,
                                                    mask, pos_rows, rot_rows)
            ok = (np.einsum("ki,ki->k", e_n, e_n) < cost[pending]) | ((pos_n <= tol)
                                                                      & (ang_n <= tol))
            acc = rows[ok]
            step = np.max(np.abs(q_new[ok] - q[acc]), axis=1) if acc.size else np.zeros(0)
            q[acc], e[acc], pos[acc], ang[acc], jac[acc] = (q_new[ok], e_n[ok], pos_n[ok],
                                                            ang_n[ok], jac_n[ok])
            active[acc[step < 1e-15]] = False  # no progress left
            pending = pending[~ok]
            if pending.size == 0:
                break
            dq[pending] *= 0.5
        active[idx[pending]] = False  # stationary: a local minimum or a joint limit
        active &= ~((pos <= tol) & (ang <= tol))
    return q, pos, ang, (pos <= tol) & (ang <= tol)
