"""Inverse kinematics along a sampled path on one branch (lecture §1, step 3).

:func:`ik_path` follows one branch along a sampled path, seeding each sample from the
previous one, and never jumps: a step whose joint change exceeds ``max_joint_step`` or whose
branch signs change is subdivided (the pose is interpolated, position linearly, orientation
by SLERP) down to 2⁻¹² of the sample step; what still jumps is a singular crossing and is
refused (``SINGULAR_PATH``). Each solve is the damped least squares of
:mod:`solvers.kinematics.dls`; the start branches come from
:func:`solvers.kinematics.ik_pose.ik_branches`.

Errors (:class:`solvers.problem.SolverError` reasons):

``SINGULAR_PATH``     the chosen branch cannot be followed continuously: it reaches a
    singularity where the branch changes or the joints would have to jump.
``JOINT_LIMIT``       the pose is reachable but not on the followed branch inside the limits.
``IK_BRANCH_LOST``    the pose is reachable but the local solve from the previous sample
    failed for another reason.
``IK_BRANCH_NOT_FOUND`` the requested branch label has no solution at the first pose.
``UNREACHABLE_POSE``  a pose no branch reaches (:class:`UnreachablePoseError`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from solvers.kinematics import dls
from solvers.kinematics.dls import ORIENTATION_TOL, POSITION_TOL, DlsSolver
from solvers.kinematics.ik_pose import (
    UnreachablePoseError,
    _as_pose,
    _deadline_check,
    _unreachable,
    best_attempt,
    ik_branches,
    interpolate_pose,
)
from solvers.problem import Reason, SolverError

MIN_SUBSTEP = 2.0**-12  # smallest fraction of a sample step tried when following a branch
FOLLOW_STRIDE = 8  # the fast follow tracks every FOLLOW_STRIDE-th sample one by one
MAX_START_CANDIDATES = 8  # start configurations tried by ik_path before giving up
SINGULAR_SIGMA = 1e-3  # smallest task-Jacobian singular value below which a pose is singular


class PathTrackingError(SolverError):
    """No IK branch can be followed along a whole path (``SINGULAR_PATH``, ``JOINT_LIMIT``,
    ``IK_BRANCH_LOST``); ``index`` is the pose where the first branch tried was lost."""

    def __init__(self, reason: Reason, index: int, message: str) -> None:
        super().__init__(reason, message, index=index)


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


def _signs_compatible(a: Sequence[int], b: Sequence[int]) -> bool:
    return all(x == 0 or y == 0 or x == y for x, y in zip(a, b, strict=True))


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
    solver = DlsSolver(robot, frame, position_tol, orientation_tol)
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
                        Reason.IK_BRANCH_NOT_FOUND,
                        "the seed does not converge to an IK solution of "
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
                raise SolverError(Reason.IK_BRANCH_NOT_FOUND,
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
            fast = _follow_coarse_then_all(robot, solver, targets, cand.q, max_joint_step,
                                           deadline, frame)
            qs, substeps = fast if fast is not None else _follow(robot, solver, targets, cand.q,
                                                                 max_joint_step, deadline)
        except _TrackFailure as fail:
            if fail.reason == Reason.UNREACHABLE_POSE:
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
        raise SolverError(Reason.IK_BRANCH_NOT_FOUND, "no start configuration for waypoint 0")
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
        return _TrackFailure(Reason.JOINT_LIMIT, fail.index, q,
                             f"{base}: joint(s) {', '.join(at_limit)} at their limit")
    if sigma < SINGULAR_SIGMA:
        return _TrackFailure(Reason.SINGULAR_PATH, fail.index, q,
                             f"{base}: the branch runs into a singularity (smallest singular "
                             f"value {sigma:.2e})")
    return _TrackFailure(Reason.IK_BRANCH_LOST, fail.index, q, f"{base} (local solve failed)")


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
    def __init__(self, reason: Reason, index: int, q, message: str, fraction: float = 1.0,
                 target=None) -> None:
        super().__init__(message)
        self.reason, self.index, self.q, self.message = reason, index, q, message
        self.fraction, self.target = fraction, target


def _follow_coarse_then_all(robot, solver: DlsSolver, targets, q0, max_joint_step, deadline,
                            frame):
    """The result of :func:`_follow` on a long path, faster, or None to run it.

    Every :data:`FOLLOW_STRIDE`-th sample is followed one by one (:func:`_follow`, subdividing
    as it does); the samples between are solved together (:func:`dls.refine_many`) from the
    joint-space interpolation of their two followed neighbours. Kept only if every sample
    converged, the branch signs along the path stay compatible and no step between two
    consecutive samples exceeds ``max_joint_step``: what following each sample would have
    guaranteed. Otherwise (or when the coarse follow fails) None, and the caller follows
    every sample, which also names where and why a path cannot be followed.
    """
    m = len(targets)
    if m <= 2 * FOLLOW_STRIDE:
        return None
    coarse = np.unique(np.concatenate([np.arange(0, m, FOLLOW_STRIDE), [m - 1]]))
    try:
        q_coarse, substeps = _follow(robot, solver, [targets[i] for i in coarse], q0,
                                     max_joint_step, deadline)
    except _TrackFailure:
        return None
    idx = np.arange(m)
    seeds = np.stack([np.interp(idx, coarse, q_coarse[:, j]) for j in range(robot.dof)],
                     axis=1)
    between = np.setdiff1d(idx, coarse)
    pos = np.array([targets[i][0] for i in between])
    rot = np.array([targets[i][1] for i in between])
    q_new, _, _, ok = dls.refine_many(robot, seeds[between], pos, rot, frame,
                                      tol=min(solver.pos_tol, solver.rot_tol))
    if not np.all(ok):
        return None
    qs = seeds
    qs[coarse] = q_coarse
    qs[between] = q_new
    if np.max(np.abs(np.diff(qs, axis=0))) > max_joint_step:
        return None
    if robot.branch_indicators:
        signs = list(robot.branch_signs(qs[0]))
        for q in qs[1:]:
            new = list(robot.branch_signs(q))
            if not _signs_compatible(signs, new):
                return None
            signs = [x if x != 0 else y for x, y in zip(signs, new, strict=True)]
    return qs, substeps


def _follow(robot, solver: DlsSolver, targets, q0, max_joint_step, deadline):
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
                raise _TrackFailure(Reason.UNREACHABLE_POSE, i, q, f"waypoint {i} not reached",
                                    fraction=s_next, target=target)
            if not ok_branch:
                raise _TrackFailure(
                    Reason.SINGULAR_PATH, i, q,
                    f"between waypoints {i - 1} and {i} the path crosses a singularity: the "
                    f"branch would change to {robot.branch_label(sol.q)!r}")
            raise _TrackFailure(
                Reason.SINGULAR_PATH, i, q,
                f"between waypoints {i - 1} and {i} the joints would jump by {step:.3g} "
                f"over {MIN_SUBSTEP:.2g} of the step (near a singularity: unbounded joint "
                "speed)")
        qs[i] = q
    return qs, substeps
