"""IK along a Cartesian path: one continuous branch, knots on demand (lecture §1 step 3).

The branch is fixed once on a dense sample of the path by
:func:`solvers.kinematics.ik.ik_path` (continuous branch, seeded from the request's seed).
Its errors carry the dense sample's ``index`` (and, when unreachable, the ``distance`` from
the workspace); they are re-addressed here to the requested Cartesian point whose segment
holds that sample, from those attributes. Knots anywhere on the path are then taken from a
cubic through the branch where it is within a thousandth of the tolerances, else solved by a
few damped Newton steps (the damped least squares of eq. 2) seeded from that cubic, so they
stay on the branch; every result is cached by path parameter.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from solvers.kinematics import dls
from solvers.kinematics.ik import PathTrackingError, UnreachablePoseError, ik, ik_path
from solvers.problem import Reason, SolverError

#: converged when the task-space residual norm is below this (m / rad)
RESIDUAL_TOL = 1e-10
#: a pose whose residual stays above this is unreachable (m / rad)
UNREACHABLE_TOL = 1e-6
#: knots come from the dense branch's cubic where its residual is within this fraction of the
#: Cartesian tolerances, measured with this margin (:class:`KnotSolver`)
SEED_ACCEPT = 1e-3
SEED_MARGIN = 1.5


def solve_path(robot, frame, positions, rotations, seed, point_of_sample):
    """IK on the dense path sample, one continuous branch (:func:`solvers.kinematics.ik.ik_path`).

    Parameters
    ----------
    positions : ndarray (m, 3), m; rotations : ndarray (m, 3, 3)
        The dense path sample.
    seed : ndarray (dof,) or None
    point_of_sample : ndarray (m,) of int
        Per sample, the requested Cartesian point whose segment holds it (0 for the start).

    Returns
    -------
    (q (m, dof), residuals (m,) in m, branch label, source note)

    Raises
    ------
    SolverError ``UNREACHABLE_POSE`` or the path-tracking reason, with ``index`` the
    requested point (not the dense sample) and a message naming it.
    """
    poses = list(zip(positions, rotations, strict=True))
    try:
        result = ik_path(robot, poses, seed=seed, frame=frame)
    except UnreachablePoseError as err:
        _check_points(robot, frame, positions, rotations, seed, point_of_sample)
        raise _on_path(err, point_of_sample, positions,
                       f"leaves the workspace ({err.distance:.6g} m from it)") from err
    except PathTrackingError as err:
        raise _on_path(err, point_of_sample, positions,
                       "cannot be followed on one IK branch") from err
    res = np.broadcast_to(np.asarray(result.residuals, dtype=float), (len(result.q),)).copy()
    return np.asarray(result.q, dtype=float), res, result.branch, "solvers.kinematics.ik"


def _check_points(robot, frame, positions, rotations, seed, point_of_sample):
    """Raise UNREACHABLE_POSE naming the first requested point that is itself unreachable
    (with its own distance from the workspace), if any."""
    last = {}
    for i, k in enumerate(point_of_sample):
        last[int(k)] = i  # the last sample of segment k is point k itself
    for k in sorted(last):
        i = last[k]
        try:
            ik(robot, (positions[i], rotations[i]), seed=seed, frame=frame, index=k)
        except UnreachablePoseError as err:
            raise SolverError(Reason.UNREACHABLE_POSE, f"point {k} is unreachable: "
                              f"{err.distance:.6g} m from the workspace ({err.message})",
                              index=k) from err


def _on_path(err: SolverError, point_of_sample, positions, what: str) -> SolverError:
    """``err`` raised at dense path sample ``err.index``, re-addressed to the requested point
    whose segment holds that sample (the inner message numbers the samples as waypoints)."""
    i = int(err.index)
    k = int(point_of_sample[i]) if 0 <= i < len(point_of_sample) else None
    where = f" at {np.round(positions[i], 6).tolist()} m" if k is not None else ""
    lead = "the point" if i == 0 or k == 0 else "the segment to this point"
    head = f"point {k}: {lead} {what}{where}" if k is not None else f"the path {what}"
    return SolverError(err.reason, f"{head} (dense path sample {i}; IK on the samples: "
                       f"{err.message})", not_applicable=err.not_applicable, index=k)


class _SeedSpline:
    """The dense IK branch as a cubic of s: a not-a-knot cubic spline per path segment (over
    the samples bracketing it), none across a boundary (the joint path may kink at a
    corner)."""

    def __init__(self, boundaries: np.ndarray, s_grid: np.ndarray, q_grid: np.ndarray):
        self.boundaries = boundaries
        self.parts = []
        for a, b in zip(boundaries[:-1], boundaries[1:], strict=True):
            lo = max(int(np.searchsorted(s_grid, a, side="right")) - 1, 0)
            hi = min(int(np.searchsorted(s_grid, b, side="left")), len(s_grid) - 1)
            self.parts.append(CubicSpline(s_grid[lo:hi + 1], q_grid[lo:hi + 1]))

    def __call__(self, s: np.ndarray) -> np.ndarray:
        seg = np.clip(np.searchsorted(self.boundaries, s, side="right") - 1, 0,
                      len(self.parts) - 1)
        if seg.min() == seg.max():
            return self.parts[int(seg[0])](s)
        out = np.empty((len(s), self.parts[0].c.shape[-1]))
        for k in np.unique(seg):
            out[seg == k] = self.parts[k](s[seg == k])
        return out


class KnotSolver:
    """IK at arbitrary path parameters, seeded from the dense branch's cubic, cached.

    ``accept`` = (errors, position tolerance, orientation tolerance): on a path segment where
    that cubic's pose residual, measured at the middle of every dense sample interval (where
    a cubic interpolant's error peaks), is within :data:`SEED_ACCEPT` of both tolerances (with
    a margin of :data:`SEED_MARGIN`), a new knot is the cubic's value itself, without Newton
    steps: the knot search then measures trajectories through knots that are off the exact
    IK by at most that, which the measured deviation includes. Elsewhere (or without
    ``accept``) the knots are solved to :data:`RESIDUAL_TOL`.
    """

    def __init__(self, robot, frame, path, s_grid: np.ndarray, q_grid: np.ndarray,
                 accept=None) -> None:
        self.robot, self.frame, self.path = robot, frame, path
        self._s = list(map(float, s_grid))
        self._cache: dict[float, np.ndarray] = {float(s): q for s, q in zip(s_grid, q_grid,
                                                                            strict=True)}
        s_grid = np.asarray(s_grid, float)
        self._seed = _SeedSpline(path.boundaries, s_grid, np.asarray(q_grid, float))
        self._seed_ok = np.zeros(len(path.boundaries) - 1, dtype=bool)
        if accept is not None and len(s_grid) > 1:
            errors, tol_p, tol_o = accept
            mid = 0.5 * (s_grid[1:] + s_grid[:-1])
            p, rot = robot.fk_many(self._seed(mid), frame)
            pos, ori = errors(p, rot, *path.poses(mid))
            seg = self.path.locate(mid)[0]
            for k in range(len(self._seed_ok)):
                own = seg == k
                self._seed_ok[k] = bool(np.any(own)) and (
                    SEED_MARGIN * float(np.max(pos[own])) <= SEED_ACCEPT * tol_p
                    and SEED_MARGIN * float(np.max(ori[own])) <= SEED_ACCEPT * tol_o)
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
            on_seed = self._seed_ok[self.path.locate(s[missing])[0]]
            if np.any(on_seed):  # the dense branch's cubic is exact enough there
                idx = np.asarray(missing)[on_seed]
                out[idx] = self._seed(s[idx])
                for i in idx:
                    self._cache[float(s[i])] = out[i]
                missing = [i for i, ok in zip(missing, on_seed, strict=True) if not ok]
        if missing:
            sm = s[missing]
            p_req, rot_req = self.path.poses(sm)
            # seed: the dense branch's cubic through its samples, segment by segment (the
            # joint path may kink at a corner), so the new knots stay on the branch and a
            # Newton step or two reaches them
            seeds = self._seed(sm)
            # every new knot at once, by the project's one DLS solver
            q_new, pos, ang, _ = dls.refine_many(self.robot, seeds, p_req, rot_req,
                                                 self.frame, tol=RESIDUAL_TOL)
            for j, i in enumerate(missing):
                q, res = q_new[j], float(np.hypot(pos[j], ang[j]))
                self.solves += 1
                if res > UNREACHABLE_TOL:
                    k = int(np.clip(np.searchsorted(self.path.boundaries, sm[j]), 0,
                                    len(self.path.boundaries) - 1))
                    raise SolverError(Reason.UNREACHABLE_POSE, f"point {k}: IK on the segment "
                                      f"to this point did not converge at path parameter "
                                      f"{sm[j]:.6g} (residual {res:.3g} m|rad)", index=k)
                self.max_residual = max(self.max_residual, res)
                self._cache[float(sm[j])] = q
                out[i] = q
        return out
