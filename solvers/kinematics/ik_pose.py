"""Inverse kinematics of one pose, with explicit branches (lecture §1, step 3).

The lecture's pipeline turns every sampled Cartesian pose into joint knots through the inverse
geometric model q = f⁻¹(x), and warns that several solutions exist. This module

* solves one pose by the damped least squares of :mod:`solvers.kinematics.dls`;
* finds the branches of a pose (:func:`ik_branches`) by multi-start from a Halton set of
  seeds over the joint box (``scipy.stats.qmc.Halton``) and labels each solution by the
  signs of the robot's branch indicators (``"shoulder+,elbow-,wrist+"``, see
  ``robots/robots.yaml``: each indicator vanishes on one singular surface, so a continuous
  motion cannot change a sign without crossing a singularity);
* says how far an unreachable pose is (:func:`best_attempt`, :class:`UnreachablePoseError`).

Errors (:class:`solvers.problem.SolverError` reasons):

``UNREACHABLE_POSE``  no IK solution at waypoint ``index``; the message and
    :class:`UnreachablePoseError` give the residual left by the best attempt (a bounded
    least-squares minimisation of the pose error from the best of all seeds): for position
    this is the distance from the workspace, e.g. ``|p| − (l1 + l2)`` for the planar arm.

Task space: only the rows of ``robot.task_mask`` are solved. Residuals are reported as
position error (m) and orientation error (rad, angle of the masked rotation-vector part).
Following a branch along a path is :mod:`solvers.kinematics.ik_follow`.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from scipy.stats import qmc

from solvers.kinematics.dls import ORIENTATION_TOL, POSITION_TOL, DlsSolver, IkSolution
from solvers.problem import Reason, SolverError


class UnreachablePoseError(SolverError):
    """``UNREACHABLE_POSE`` with the waypoint ``index`` and the best attempt's residuals."""

    def __init__(self, index: int, distance: float, orientation_distance: float,
                 message: str) -> None:
        super().__init__(Reason.UNREACHABLE_POSE, message, index=index)
        self.distance = distance  # m
        self.orientation_distance = orientation_distance  # rad


# ====================================================================== poses
def _as_pose(pose, index: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    where = "" if index is None else f"pose {index}: "
    try:
        p, rot = pose
    except (TypeError, ValueError):
        raise ValueError(f"{where}a pose is a pair (position (3,), rotation (3, 3))") from None
    p = np.asarray(p, dtype=float)
    rot = np.asarray(rot, dtype=float)
    if p.shape != (3,) or rot.shape != (3, 3):
        raise ValueError(f"{where}position shape {p.shape}, rotation shape {rot.shape}; "
                         "expected (3,) and (3, 3)")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(rot))):
        raise ValueError(f"{where}NaN or inf in the pose")
    ortho = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if ortho > 1e-6 or np.linalg.det(rot) < 0:
        raise ValueError(f"{where}rotation is not a proper rotation matrix "
                         f"(|RᵀR − I| = {ortho:.2e})")
    return p, rot


def interpolate_pose(a, b, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose at fraction s in [0, 1] from a to b: position linear (eq. 3), rotation SLERP (eq. 7)."""
    pa, ra = a
    pb, rb = b
    p = (1.0 - s) * pa + s * pb
    rot = ra @ pin.exp3(s * pin.log3(ra.T @ rb))
    return p, rot


def quaternion_to_rotation(quat_xyzw) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion given as (x, y, z, w)."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion {quat_xyzw} has no direction")
    return np.array(pin.Quaternion(w / n, x / n, y / n, z / n).toRotationMatrix())


# ====================================================================== seeds
def halton(n: int, d: int) -> np.ndarray:
    """The first n points after 0 of the unscrambled d-dimensional Halton sequence (n, d)
    (``scipy.stats.qmc.Halton``: radical inverses in the first d primes)."""
    gen = qmc.Halton(d, scramble=False)
    gen.fast_forward(1)
    return gen.random(n)


def _seeds(robot, n: int) -> np.ndarray:
    """n deterministic, well spread seeds over the joint box (Halton), shape (n, dof)."""
    lo, hi = robot.seed_box()
    return lo + halton(n, robot.dof) * (hi - lo)


def _default_seed_count(robot) -> int:
    return 16 if robot.dof <= 2 else (32 if robot.dof <= 4 else 128)


def _refine_distance(solver: DlsSolver, q0, target) -> tuple[np.ndarray, float, float]:
    """Bounded least squares of the pose error from q0: the best reachable approximation."""
    from scipy.optimize import least_squares

    lo, hi = solver.lower, solver.upper
    # least_squares wants finite, strictly ordered bounds and x0 strictly inside
    q0 = np.clip(q0, lo, hi)

    def fun(q):
        return -solver.error(q, target)[0]

    def jac(q):
        return solver.error(q, target)[3]

    try:
        res = least_squares(fun, q0, jac=jac, bounds=(lo, hi), method="trf", xtol=1e-15,
                            ftol=1e-15, gtol=1e-15, max_nfev=400)
        q = res.x
    except ValueError:
        q = q0
    pos, rot = solver.value(q, target)
    return q, pos, rot


def _wrap_near(robot, q, ref) -> np.ndarray:
    """Move revolute joints by multiples of 2π towards ref, staying inside the limits."""
    q = np.array(q, dtype=float)
    for i, j in enumerate(robot.joints):
        if j.kind == "prismatic":
            continue
        k = round((ref[i] - q[i]) / (2 * math.pi))
        cand = q[i] + 2 * math.pi * k
        if robot.lower[i] <= cand <= robot.upper[i]:
            q[i] = cand
    return q


def _deadline_check(deadline) -> None:
    if deadline is not None:
        deadline.check()


# ====================================================================== public API
def ik_branches(robot, pose, frame: str | None = None, seed=None, n_seeds: int | None = None,
                deadline=None, position_tol: float = POSITION_TOL,
                orientation_tol: float = ORIENTATION_TOL) -> list[IkSolution]:
    """All distinct IK solutions found for one pose, one per branch label.

    Multi-start DLS from ``n_seeds`` Halton seeds over the joint box (plus ``seed``
    and the robot's home). Per branch label the solution nearest to ``seed`` (default: home)
    is kept, revolute joints moved by multiples of 2π towards it where the limits allow.
    The search stops early once every sign combination of the indicators has been found.
    Robots without branch indicators (redundant URDF arms) get clusters of solutions more
    than 1e-3 rad apart, labelled ``"#0"``, ``"#1"``, ... by distance from the reference.

    Returns
    -------
    list of IkSolution, converged only, sorted by joint distance from the reference;
    empty if the pose is unreachable.
    """
    target = _as_pose(pose)
    solver = DlsSolver(robot, frame, position_tol, orientation_tol)
    ref = robot.home if seed is None else np.asarray(seed, dtype=float)
    seeds = [ref, robot.home, *_seeds(robot, n_seeds or _default_seed_count(robot))]
    found: list[IkSolution] = []
    labels: set[str] = set()
    all_labels = 2 ** len(robot.branch_indicators) if robot.branch_indicators else 0
    for s in seeds:
        _deadline_check(deadline)
        sol = solver.solve(s, target)
        if sol.converged:
            q = _wrap_near(robot, sol.q, ref)
            found.append(IkSolution(q, sol.label, sol.position_error, sol.orientation_error,
                                    True, sol.iterations))
            labels.add(sol.label)
            if all_labels and len(labels) >= all_labels:
                break  # every sign combination found: a label is one solution (mod 2π)
    found.sort(key=lambda s: float(np.linalg.norm(s.q - ref)))
    out: list[IkSolution] = []
    if robot.branch_indicators:
        seen: set[str] = set()
        for s in found:
            if s.label not in seen:
                seen.add(s.label)
                out.append(s)
    else:
        for s in found:
            if all(np.max(np.abs(s.q - o.q)) > 1e-3 for o in out):
                out.append(s)
        out = [IkSolution(s.q, f"#{i}", s.position_error, s.orientation_error, True,
                          s.iterations) for i, s in enumerate(out)]
    return out


def best_attempt(robot, pose, frame: str | None = None, seed=None,
                 n_seeds: int | None = None, deadline=None, mask=None) -> IkSolution:
    """The configuration closest to the pose: smallest residual over all seeds, refined by a
    bounded least-squares solve. Its residual is the pose's distance from the workspace.

    ``mask``: task rows to use instead of ``robot.task_mask`` (e.g. position rows only)."""
    target = _as_pose(pose)
    solver = DlsSolver(robot, frame, POSITION_TOL, ORIENTATION_TOL, mask)
    ref = robot.home if seed is None else np.asarray(seed, dtype=float)
    best = None
    for s in [ref, *_seeds(robot, n_seeds or min(32, _default_seed_count(robot)))]:
        _deadline_check(deadline)
        sol = solver.solve(s, target, max_iter=100, label=False)
        if best is None or sol.residual < best.residual:
            best = sol
        if sol.converged:
            return sol
    q, pos, rot = _refine_distance(solver, best.q, target)
    if math.hypot(pos, rot) > best.residual:
        q, pos, rot = best.q, best.position_error, best.orientation_error
    label = robot.branch_label(q) if robot.branch_indicators else ""
    return IkSolution(q, label, pos, rot, pos <= POSITION_TOL and rot <= ORIENTATION_TOL)


def _unreachable(robot, index: int, best: IkSolution, target, frame,
                 deadline) -> UnreachablePoseError:
    """UNREACHABLE_POSE for waypoint ``index``, with the distance from the workspace.

    ``distance`` is the position-only distance (the smallest |p_target − p(q)| over the joint
    box), ``orientation_distance`` the orientation error of the closest full pose.
    """
    if not robot.controls_orientation:
        return UnreachablePoseError(
            index, best.position_error, 0.0,
            f"waypoint {index} is unreachable for robot {robot.name!r}: its position is "
            f"{best.position_error:.6g} m from the workspace")
    pos_rows = [i for i in robot.task_mask if i < 3]
    pos_only = best_attempt(robot, target, frame, best.q, deadline=deadline, mask=pos_rows)
    if pos_only.converged:
        return UnreachablePoseError(
            index, 0.0, best.orientation_error,
            f"waypoint {index} is unreachable for robot {robot.name!r}: its position is in the "
            f"workspace but not with this orientation; the closest pose is "
            f"{best.position_error:.6g} m and {best.orientation_error:.6g} rad away")
    return UnreachablePoseError(
        index, pos_only.position_error, best.orientation_error,
        f"waypoint {index} is unreachable for robot {robot.name!r}: its position is "
        f"{pos_only.position_error:.6g} m from the workspace (closest full pose: "
        f"{best.position_error:.6g} m and {best.orientation_error:.6g} rad away)")


def ik(robot, pose, seed=None, frame: str | None = None, deadline=None,
       position_tol: float = POSITION_TOL, orientation_tol: float = ORIENTATION_TOL,
       index: int = 0) -> IkSolution:
    """Solve one pose: DLS from ``seed`` (default: home), multi-start if that fails.

    Raises
    ------
    UnreachablePoseError (SolverError ``UNREACHABLE_POSE``) naming ``index`` and the distance.
    """
    target = _as_pose(pose, index)
    solver = DlsSolver(robot, frame, position_tol, orientation_tol)
    start = robot.home if seed is None else np.asarray(seed, dtype=float)
    if start.shape != (robot.dof,) or not np.all(np.isfinite(start)):
        raise ValueError(f"seed has shape {start.shape} or is not finite; expected ({robot.dof},)")
    sol = solver.solve(start, target, max_iter=100)
    if sol.converged:
        return sol
    sols = ik_branches(robot, target, frame, seed=start, deadline=deadline,
                       position_tol=position_tol, orientation_tol=orientation_tol)
    if sols:
        return sols[0]
    raise _unreachable(robot, index, best_attempt(robot, target, frame, start,
                                                  deadline=deadline), target, frame, deadline)
