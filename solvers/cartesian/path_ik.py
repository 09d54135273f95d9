"""IK along a Cartesian path: one continuous branch, knots on demand (lecture §1 step 3).

The branch is fixed once on a dense sample of the path by the kinematics work's
``solvers.kinematics.ik.ik_path`` (continuous branch, seeded from the request's seed); when
that module is not available a minimal adapter here does the same by sequential damped
least squares from the seed (or the robot's home). Knots anywhere on the path are then
solved by a few damped Newton steps seeded from the nearest already-solved path parameter,
so they stay on the branch; every result is cached by path parameter.
"""

from __future__ import annotations

import numpy as np

from solvers.problem import SolverError

#: converged when the task-space residual norm is below this (m / rad)
RESIDUAL_TOL = 1e-10
#: a pose whose residual stays above this is unreachable (m / rad)
UNREACHABLE_TOL = 1e-6


def dls_refine(robot, frame, q: np.ndarray, p_target: np.ndarray, rot_target: np.ndarray,
               mask, iterations: int = 60, damping: float = 1e-6) -> tuple[np.ndarray, float]:
    """Damped Newton on the task error from ``q``; returns (q, residual norm)."""
    q = np.array(q, dtype=float)
    mask = list(mask)
    res = np.inf
    for _ in range(iterations):
        p, rot, jac = robot.fk_jacobian(q, frame)
        err = robot.pose_error_vector(p, rot, p_target, rot_target)[mask]
        res = float(np.linalg.norm(err))
        if res < RESIDUAL_TOL:
            break
        jm = jac[mask]
        step = jm.T @ np.linalg.solve(jm @ jm.T + damping * np.eye(len(mask)), err)
        norm = float(np.linalg.norm(step))
        if norm > 0.5:  # trust region: stay near the seed's branch
            step *= 0.5 / norm
        q = q + step
    return q, res


def _own_ik_path(robot, frame, positions, rotations, seed, point_of_sample):
    """Sequential DLS along the samples from the seed (adapter when ik_path is missing)."""
    q = np.array(robot.home if seed is None else seed, dtype=float)
    out = np.empty((len(positions), robot.dof))
    residuals = np.empty(len(positions))
    for i in range(len(positions)):
        q, res = dls_refine(robot, frame, q, positions[i], rotations[i], robot.task_mask,
                            iterations=200 if i == 0 else 60)
        if res > UNREACHABLE_TOL:
            k = int(point_of_sample[i])
            raise SolverError("UNREACHABLE_POSE", f"point {k}: the path leaves the workspace "
                              f"(IK residual {res:.3g} m/rad at sample {i})")
        out[i], residuals[i] = q, res
    return out, residuals, robot.branch_label(out[0]) if hasattr(robot, "branch_label") else ""


def solve_path(robot, frame, positions, rotations, seed, point_of_sample):
    """IK on the dense path sample, one continuous branch.

    Returns (q (m, dof), residuals (m,), branch label, source note).
    """
    try:
        from solvers.kinematics import ik as kin_ik
    except ImportError:
        kin_ik = None
    if kin_ik is not None and hasattr(kin_ik, "ik_path"):
        poses = [(positions[i], rotations[i]) for i in range(len(positions))]
        try:
            result = _call_ik_path(kin_ik, robot, poses, seed, frame)
        except SolverError as err:
            if err.reason == "UNREACHABLE_POSE" and hasattr(kin_ik, "ik"):
                _check_points(kin_ik, robot, frame, positions, rotations, seed,
                              point_of_sample)
            out = SolverError(err.reason, _point_message(err.message, point_of_sample,
                                                         positions),
                              not_applicable=err.not_applicable)
            out.index = int(point_of_sample[getattr(err, "index", 0) or 0]) \
                if 0 <= (getattr(err, "index", 0) or 0) < len(point_of_sample) else None
            raise out from err
        q = np.asarray(_field(result, ("q", "positions", "qs", "solutions")), dtype=float)
        res = np.asarray(_field(result, ("residuals", "residual"), default=np.zeros(len(q))),
                         dtype=float)
        branch = _field(result, ("branch", "branch_label", "label"), default="")
        return q, np.broadcast_to(res, (len(q),)).copy(), str(branch), "solvers.kinematics.ik"
    q, res, branch = _own_ik_path(robot, frame, positions, rotations, seed, point_of_sample)
    return q, res, branch, "solvers.cartesian.inverse (sequential DLS adapter)"


def _check_points(kin_ik, robot, frame, positions, rotations, seed, point_of_sample):
    """Raise UNREACHABLE_POSE naming the first requested point that is itself unreachable
    (with its own distance from the workspace), if any."""
    firsts = {}
    for i, k in enumerate(point_of_sample):
        firsts.setdefault(int(k), i)
    last = {}
    for i, k in enumerate(point_of_sample):
        last[int(k)] = i  # the last sample of segment k is point k itself
    for k in sorted(last):
        i = last[k]
        try:
            kin_ik.ik(robot, (positions[i], rotations[i]), seed=seed, frame=frame, index=k)
        except SolverError as err:
            dist = getattr(err, "distance", None)
            out = SolverError("UNREACHABLE_POSE", f"point {k} is unreachable"
                              + ("" if dist is None else f": {dist:.6g} m from the workspace")
                              + f" ({err.message})")
            out.index = k
            raise out from err


def _call_ik_path(kin_ik, robot, poses, seed, frame):
    import inspect

    params = inspect.signature(kin_ik.ik_path).parameters
    kwargs = {}
    if "seed" in params:
        kwargs["seed"] = seed
    if "frame" in params:
        kwargs["frame"] = frame
    return kin_ik.ik_path(robot, poses, **kwargs)


def _field(obj, names, default=None):
    for n in names:
        if hasattr(obj, n):
            return getattr(obj, n)
    if default is not None:
        return default
    raise AttributeError(f"IK path result has none of {names}")


def _point_message(message: str, point_of_sample, positions=None) -> str:
    """Translate 'waypoint/pose i' of an IK message on the dense path sample into the
    Cartesian point whose segment contains that sample."""
    import re

    m = re.search(r"(?:waypoint|pose|sample|index)\D{0,3}(\d+)", message)
    if not m:
        return message
    i = int(m.group(1))
    if not 0 <= i < len(point_of_sample):
        return message
    k = int(point_of_sample[i])
    where = "" if positions is None else f" at {np.round(positions[i], 6).tolist()} m"
    rest = message[:m.start()] + "that pose" + message[m.end():]
    lead = "the point" if i == 0 or k == 0 else "the segment to this point"
    return f"point {k}: {lead} leaves the workspace{where} (dense path sample {i}): {rest}"


class KnotSolver:
    """IK at arbitrary path parameters, seeded from the nearest solved one, cached."""

    def __init__(self, robot, frame, path, s_grid: np.ndarray, q_grid: np.ndarray) -> None:
        self.robot, self.frame, self.path = robot, frame, path
        self._s = list(map(float, s_grid))
        self._cache: dict[float, np.ndarray] = {float(s): q for s, q in zip(s_grid, q_grid,
                                                                            strict=True)}
        self.s_sorted = np.array(sorted(self._cache))
        self.q_sorted = np.array([self._cache[s] for s in self.s_sorted])
        self.max_residual = 0.0
        self.solves = 0

    def __call__(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        out = np.empty((len(s), self.robot.dof))
        missing = []
        for i, si in enumerate(s):
            q = self._cache.get(float(si))
            if q is None:
                missing.append(i)
            else:
                out[i] = q
        if missing:
            sm = s[missing]
            p_req, rot_req = self.path.poses(sm)
            idx = np.clip(np.searchsorted(self.s_sorted, sm), 1, len(self.s_sorted) - 1)
            left = self.s_sorted[idx - 1]
            right = self.s_sorted[idx]
            # seed: linear blend of the two bracketing grid solutions (same branch)
            f = ((sm - left) / np.maximum(right - left, 1e-300))[:, None]
            seeds = (1 - f) * self.q_sorted[idx - 1] + f * self.q_sorted[idx]
            for j, i in enumerate(missing):
                q, res = dls_refine(self.robot, self.frame, seeds[j], p_req[j], rot_req[j],
                                    self.robot.task_mask)
                self.solves += 1
                if res > UNREACHABLE_TOL:
                    raise SolverError("UNREACHABLE_POSE", f"IK did not converge at path "
                                      f"parameter {sm[j]:.6g} (residual {res:.3g})")
                self.max_residual = max(self.max_residual, res)
                self._cache[float(sm[j])] = q
                out[i] = q
        return out
