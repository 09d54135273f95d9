"""Numeric inverse kinematics with explicit branches (lecture §1, step 3).

The lecture's pipeline turns every sampled Cartesian pose into joint knots through the inverse
geometric model q = f⁻¹(x), and warns that several solutions exist. This module

* solves one pose by damped least squares on the Pinocchio Jacobian (Levenberg–Marquardt with
  Sugihara's damping λ = ½‖e‖² + λ̄, backtracking, joint limits by projection):
  ``Δq = (Jᵀ J + λ I)⁻¹ Jᵀ e`` — the pseudo-inverse of eq. 2 made safe near singularities; for a
  redundant arm (dof > task rows) it is the damped minimum-norm step;
* finds the branches of a pose (:func:`ik_branches`) by multi-start from a Halton set of
  seeds over the joint box and labels each solution by the signs of the robot's branch
  indicators (``"shoulder+,elbow-,wrist+"``, see ``robots/robots.yaml``: each indicator
  vanishes on one singular surface, so a continuous motion cannot change a sign without
  crossing a singularity);
* follows one branch along a sampled path (:func:`ik_path`), seeding each sample from the
  previous one, and never jumps: a step whose joint change exceeds ``max_joint_step`` or whose
  branch signs change is subdivided (the pose is interpolated, position linearly, orientation
  by SLERP) down to 2⁻¹² of the sample step; what still jumps is a singular crossing and is
  refused (``SINGULAR_PATH``).

Errors (:class:`solvers.problem.SolverError` reasons):

``UNREACHABLE_POSE``  no IK solution at waypoint ``index``; the message and
    :class:`UnreachablePoseError` give the residual left by the best attempt (a bounded
    least-squares minimisation of the pose error from the best of all seeds): for position
    this is the distance from the workspace, e.g. ``|p| − (l1 + l2)`` for the planar arm.
``SINGULAR_PATH``     the chosen branch cannot be followed continuously: it reaches a
    singularity where the branch changes or the joints would have to jump.
``JOINT_LIMIT``       the pose is reachable but not on the followed branch inside the limits.
``IK_BRANCH_LOST``    the pose is reachable but the local solve from the previous sample
    failed for another reason.
``IK_BRANCH_NOT_FOUND`` the requested branch label has no solution at the first pose.

Task space: only the rows of ``robot.task_mask`` are solved (the planar arm: x, y; the SCARA:
x, y, z and yaw). Other components of a requested pose are ignored. Residuals are reported as
position error (m) and orientation error (rad, angle of the masked rotation-vector part).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from solvers.problem import SolverError

POSITION_TOL = 1e-10  # m
ORIENTATION_TOL = 1e-10  # rad
MIN_SUBSTEP = 2.0**-12  # smallest fraction of a sample step tried when following a branch
MAX_START_CANDIDATES = 8  # start configurations tried by ik_path before giving up
SINGULAR_SIGMA = 1e-3  # smallest task-Jacobian singular value below which a pose is singular


class UnreachablePoseError(SolverError):
    """``UNREACHABLE_POSE`` with the waypoint ``index`` and the best attempt's residuals."""

    def __init__(self, index: int, distance: float, orientation_distance: float,
                 message: str) -> None:
        super().__init__("UNREACHABLE_POSE", message)
        self.index = index
        self.distance = distance  # m
        self.orientation_distance = orientation_distance  # rad


class PathTrackingError(SolverError):
    """No IK branch can be followed along a whole path (``SINGULAR_PATH``, ``JOINT_LIMIT``,
    ``IK_BRANCH_LOST``); ``index`` is the pose where the first branch tried was lost."""

    def __init__(self, reason: str, index: int, message: str) -> None:
        super().__init__(reason, message)
        self.index = index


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


@dataclass(frozen=True)
class IkPathResult:
    """A path's joint knots on one branch.

    q : ndarray (m, dof); branch : the label kept end to end; residuals : (m,) position error
    in m; orientation_residuals : (m,) in rad; max_residual, max_orientation_residual : their
    maxima; substeps : extra intermediate solves made to follow the branch; attempts : per
    branch tried before the chosen one, (label, reason message); seed_branch : the branch the
    seed converged to at pose 0 (None without seed or if it did not converge there).
    """

    q: np.ndarray
    branch: str
    residuals: np.ndarray
    max_residual: float
    orientation_residuals: np.ndarray
    max_orientation_residual: float
    substeps: int = 0
    attempts: list[tuple[str, str]] = field(default_factory=list)
    seed_branch: str | None = None  # branch of the seed's own solution at pose 0, if any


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


# ====================================================================== single pose, local
class _Solver:
    """Scratch state for repeated solves on one robot/frame (one Pinocchio Data)."""

    def __init__(self, robot, frame: str | None, pos_tol: float, rot_tol: float,
                 mask=None) -> None:
        self.robot = robot
        self.model = robot.pin_model
        self.data = self.model.createData()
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
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pl = pin.updateFramePlacement(model, data, self.fid)
        jac = pin.getFrameJacobian(model, data, self.fid, pin.LOCAL_WORLD_ALIGNED)
        p_t, r_t = target
        e = np.empty(6)
        e[:3] = p_t - pl.translation
        err_rot = r_t @ pl.rotation.T
        e[3:] = pin.log3(err_rot)
        if self.rot_rows.size:
            # d/dq log3(R_t Rᵀ) = -Jlog3(R_t Rᵀ) J_ω  (exact Newton direction for rotations)
            jac = np.array(jac)
            jac[3:] = pin.Jlog3(err_rot) @ jac[3:]
        em = e[self.mask]
        pos = float(np.linalg.norm(e[self.pos_rows])) if self.pos_rows.size else 0.0
        rot = float(np.linalg.norm(e[self.rot_rows])) if self.rot_rows.size else 0.0
        return em, pos, rot, jac[self.mask]

    def value(self, q, target):
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        pl = pin.updateFramePlacement(model, data, self.fid)
        e = np.empty(6)
        e[:3] = target[0] - pl.translation
        e[3:] = pin.log3(target[1] @ pl.rotation.T)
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


_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79,
           83, 89, 97, 101, 103, 107, 109, 113, 127, 131, 137, 139, 149, 151, 157, 163, 167,
           173, 179, 181, 191, 193, 197, 199, 211, 223, 227, 229, 233, 239, 241, 251, 257,
           263, 269, 271, 277, 281, 283, 293, 307, 311)


def _halton(n: int, d: int) -> np.ndarray:
    """First n points (skipping 0) of the d-dimensional Halton sequence, shape (n, d)."""
    out = np.empty((n, d))
    idx = np.arange(1, n + 1)
    for k in range(d):
        base = _PRIMES[k % len(_PRIMES)]
        # later dimensions reuse primes with a shift so they stay distinct
        i = idx + 17 * (k // len(_PRIMES))
        f, r = np.ones(n), np.zeros(n)
        while np.any(i > 0):
            f = f / base
            r = r + f * (i % base)
            i = i // base
        out[:, k] = r
    return out


def _seeds(robot, n: int) -> np.ndarray:
    """n deterministic, well spread seeds over the joint box (Halton), shape (n, dof)."""
    lo, hi = robot.seed_box()
    return lo + _halton(n, robot.dof) * (hi - lo)


def _default_seed_count(robot) -> int:
    return 16 if robot.dof <= 2 else (32 if robot.dof <= 4 else 128)


def _refine_distance(solver: _Solver, q0, target) -> tuple[np.ndarray, float, float]:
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


def _signs_compatible(a: Sequence[int], b: Sequence[int]) -> bool:
    return all(x == 0 or y == 0 or x == y for x, y in zip(a, b, strict=True))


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
    solver = _Solver(robot, frame, position_tol, orientation_tol)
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
    solver = _Solver(robot, frame, POSITION_TOL, ORIENTATION_TOL, mask)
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
    solver = _Solver(robot, frame, position_tol, orientation_tol)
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


def ik_path(robot, poses, seed=None, branch: str | None = None, frame: str | None = None,
            deadline=None, max_joint_step: float = 0.25,
            position_tol: float = POSITION_TOL,
            orientation_tol: float = ORIENTATION_TOL,
            strict_seed_branch: bool = False) -> IkPathResult:
    """Joint knots for a sampled path, all on one IK branch.

    Parameters
    ----------
    poses : sequence of (position (3,), rotation (3, 3)), length m >= 1
        Consecutive samples of the Cartesian path (m, base frame).
    seed : ndarray (dof,), optional
        Start configuration hint (e.g. the robot's current joints). Its branch is tried first.
    branch : str, optional
        Branch label to keep (as in :func:`ik_branches`); error if absent at the first pose.
    max_joint_step : float
        Largest |Δq_j| (rad or m) accepted between two solves without subdividing the step.
    strict_seed_branch : bool
        With a seed and no ``branch``: only the seed's branch is tried (the robot is there).

    Branch choice: ``branch`` if given; else the seed's branch, then the other branches of the
    first pose by joint distance from the seed (or home). The first branch that can be
    followed over the whole path is returned; ``attempts`` says why the earlier ones failed.

    Raises
    ------
    UnreachablePoseError  a pose no branch reaches (index, distance).
    PathTrackingError     SINGULAR_PATH / JOINT_LIMIT: no branch can be followed end to end
                          (``index``: where the first branch tried was lost);
                          IK_BRANCH_NOT_FOUND: ``branch`` has no solution at the first pose.
    """
    targets = [_as_pose(p, i) for i, p in enumerate(poses)]
    if not targets:
        raise ValueError("ik_path needs at least one pose")
    if max_joint_step <= 0 or not math.isfinite(max_joint_step):
        raise ValueError(f"max_joint_step must be positive, got {max_joint_step}")
    solver = _Solver(robot, frame, position_tol, orientation_tol)
    ref = robot.home if seed is None else np.asarray(seed, dtype=float)
    if ref.shape != (robot.dof,) or not np.all(np.isfinite(ref)):
        raise ValueError(f"seed has shape {ref.shape} or is not finite; expected ({robot.dof},)")

    seed_branch: list[str | None] = [None]

    def candidates():
        """Start configurations in order of preference (branches computed only if needed)."""
        tried: set[str] = set()
        if seed is not None:
            local = solver.solve(ref, targets[0], max_iter=100)
            if local.converged:
                seed_branch[0] = local.label
            if local.converged and (branch is None or local.label == branch):
                tried.add(local.label)
                yield local
            if strict_seed_branch and branch is None:
                if not local.converged:
                    raise SolverError(
                        "IK_BRANCH_NOT_FOUND", "the seed does not converge to an IK solution of "
                        f"waypoint 0 (residual {local.position_error:.3g} m, "
                        f"{local.orientation_error:.3g} rad)")
                return
        branches = ik_branches(robot, targets[0], frame, seed=ref, deadline=deadline,
                               position_tol=position_tol, orientation_tol=orientation_tol)
        if not branches and not tried:
            raise _unreachable(robot, 0, best_attempt(robot, targets[0], frame, ref,
                                                      deadline=deadline),
                               targets[0], frame, deadline)
        if branch is not None:
            chosen = [b for b in branches if b.label == branch]
            if not chosen and not tried:
                raise SolverError("IK_BRANCH_NOT_FOUND",
                                  f"branch {branch!r} has no IK solution at waypoint 0; found: "
                                  f"{', '.join(b.label for b in branches) or 'none'}")
            branches = chosen
        count = 0
        for b in branches:
            if b.label in tried and b.label:
                continue
            tried.add(b.label)
            yield b
            count += 1
            if count >= MAX_START_CANDIDATES:
                return

    attempts: list[tuple[str, str]] = []
    first_error: PathTrackingError | None = None
    for cand in candidates():
        try:
            qs, substeps = _follow(robot, solver, targets, cand.q, max_joint_step, deadline)
        except _TrackFailure as fail:
            if fail.reason == "UNREACHABLE":
                best = best_attempt(robot, targets[fail.index], frame, fail.q, deadline=deadline)
                if not best.converged:
                    raise _unreachable(robot, fail.index, best, targets[fail.index], frame,
                                       deadline) from None
                where = f"waypoint {fail.index}"
                if fail.fraction < 1.0:
                    best = best_attempt(robot, fail.target, frame, fail.q, deadline=deadline)
                    if not best.converged:
                        raise UnreachablePoseError(
                            fail.index, best.position_error, best.orientation_error,
                            f"the path between waypoints {fail.index - 1} and {fail.index} "
                            f"leaves the workspace of robot {robot.name!r} (at fraction "
                            f"{fail.fraction:.4f} of the step, {best.position_error:.6g} m "
                            "away): sample the path more densely") from None
                    where = (f"the pose at fraction {fail.fraction:.4f} between waypoints "
                             f"{fail.index - 1} and {fail.index}")
                fail = _classify_lost_branch(robot, frame, fail, where, cand.label)
            err = PathTrackingError(fail.reason, fail.index, fail.message)
            attempts.append((cand.label, fail.message))
            if first_error is None:
                first_error = err
            continue
        pos = np.empty(len(targets))
        rot = np.empty(len(targets))
        for i, (q, t) in enumerate(zip(qs, targets, strict=True)):
            pos[i], rot[i] = solver.value(q, t)
        label = _path_label(robot, qs)
        return IkPathResult(qs, label, pos, float(pos.max()), rot, float(rot.max()), substeps,
                            attempts, seed_branch[0])
    if first_error is None:  # pragma: no cover - candidates() raises before this
        raise SolverError("IK_BRANCH_NOT_FOUND", "no start configuration for waypoint 0")
    tried = "; ".join(f"{lab or '(unlabelled)'}: {msg}" for lab, msg in attempts)
    raise PathTrackingError(first_error.reason, first_error.index, "no IK branch can be "
                            f"followed along the whole path. Tried {tried}")


def _classify_lost_branch(robot, frame, fail, where: str, label: str) -> _TrackFailure:
    """Why a reachable pose could not be reached on the followed branch."""
    q = fail.q
    sigma = robot.min_singular_value(q, frame)
    at_limit = [j.name for j, v, lo, hi in zip(robot.joints, q, robot.lower, robot.upper,
                                               strict=True)
                if v <= lo + 1e-9 or v >= hi - 1e-9]
    base = (f"{where} is reachable, but not continuously from waypoint {fail.index - 1} on "
            f"branch {label or '(unlabelled)'!r}")
    if at_limit:
        return _TrackFailure("JOINT_LIMIT", fail.index, q,
                             f"{base}: joint(s) {', '.join(at_limit)} at their limit")
    if sigma < SINGULAR_SIGMA:
        return _TrackFailure("SINGULAR_PATH", fail.index, q,
                             f"{base}: the branch runs into a singularity (smallest singular "
                             f"value {sigma:.2e})")
    return _TrackFailure("IK_BRANCH_LOST", fail.index, q, f"{base} (local solve failed)")


def _path_label(robot, qs: np.ndarray) -> str:
    """The branch label of a path: per indicator the first non-zero sign along it."""
    if not robot.branch_indicators:
        return ""
    signs = [0] * len(robot.branch_indicators)
    for q in qs:
        for k, s in enumerate(robot.branch_signs(q)):
            if signs[k] == 0:
                signs[k] = s
        if all(signs):
            break
    sym = {1: "+", -1: "-", 0: "0"}
    return ",".join(f"{ind.name}{sym[s]}"
                    for ind, s in zip(robot.branch_indicators, signs, strict=True))


class _TrackFailure(Exception):
    def __init__(self, reason: str, index: int, q, message: str, fraction: float = 1.0,
                 target=None) -> None:
        super().__init__(message)
        self.reason, self.index, self.q, self.message = reason, index, q, message
        self.fraction, self.target = fraction, target


def _follow(robot, solver: _Solver, targets, q0, max_joint_step, deadline):
    """Track one branch from q0 over all targets; returns (qs (m, dof), substeps)."""
    labelled = bool(robot.branch_indicators)
    signs = list(robot.branch_signs(q0)) if labelled else []
    qs = np.empty((len(targets), robot.dof))
    qs[0] = q0
    q = np.array(q0, dtype=float)
    substeps = 0
    for i in range(1, len(targets)):
        _deadline_check(deadline)
        a, b = targets[i - 1], targets[i]
        s, ds = 0.0, 1.0
        while s < 1.0:
            s_next = min(1.0, s + ds)
            target = b if s_next >= 1.0 else interpolate_pose(a, b, s_next)
            sol = solver.solve(q, target, label=False)
            step = float(np.max(np.abs(sol.q - q)))
            new_signs = list(robot.branch_signs(sol.q)) if labelled else []
            ok_branch = _signs_compatible(signs, new_signs) if labelled else True
            if sol.converged and step <= max_joint_step and ok_branch:
                q = sol.q
                s = s_next
                if labelled:
                    signs = [x if x != 0 else y for x, y in zip(signs, new_signs, strict=True)]
                if s < 1.0:
                    substeps += 1
                ds = min(1.0, 2.0 * ds)
                continue
            if ds > MIN_SUBSTEP:
                ds *= 0.5
                continue
            if deadline is not None:
                deadline.check()
            if not sol.converged:
                raise _TrackFailure("UNREACHABLE", i, q, f"waypoint {i} not reached",
                                    fraction=s_next, target=target)
            if not ok_branch:
                raise _TrackFailure(
                    "SINGULAR_PATH", i, q,
                    f"between waypoints {i - 1} and {i} the path crosses a singularity: the "
                    f"branch would change to {robot.branch_label(sol.q)!r}")
            raise _TrackFailure(
                "SINGULAR_PATH", i, q,
                f"between waypoints {i - 1} and {i} the joints would jump by {step:.3g} "
                f"over {MIN_SUBSTEP:.2g} of the step (near a singularity: unbounded joint "
                "speed)")
        qs[i] = q
    return qs, substeps
