"""The requested Cartesian motion as the dense check sees it: error channels at given times.

:class:`Checker` holds robot, frame, path and time law; :meth:`Checker.errors_at` gives, at
trajectory times t, the error channels that :mod:`solvers.cartesian.deviation` samples
(textbook §5):
path position and orientation deviation (against the nearest path point), timing position
and orientation deviation (against the same path parameter s(t) of the time law) and the
speed deviation. :class:`PoseErrors` masks them to the task's axes: position errors use the
task's position axes, orientation errors the controlled rotation axes (the rotation angle
with all three, the norm of the controlled rotation-vector components otherwise: SCARA yaw;
0 for the planar arm).

The nearest point: in closed form on the segment of the guess and, where they lie on other
segments, on those of the neighbourhood's two ends, each clipped to the neighbourhood (a
line's projection; an arc's angle about its centre, when all three position axes count),
with the path's segment boundaries in it as further candidates; otherwise (an arc seen
through some position axes only) Gauss-Newton steps ``sigma += (x - P) . P' / |P'|^2`` from
the same-parameter guess. Every candidate is a point of the path, so the distance found is
never below the true one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from solvers.cartesian.orientation import rotation_angle, rotation_vector
from solvers.cartesian.rows import row_dot, row_norm

#: Gauss-Newton steps of the nearest-point search (at most; a line needs one)
NEAREST_STEPS = 3
#: half-width of the nearest-point neighbourhood, in multiples of the distance to the guess
#: along the path (2 covers every nearer point of a straight path; a margin for curvature)
NEIGHBOURHOOD = 3.0

# error channels
PATH_POS, PATH_ORI, TIME_POS, TIME_ORI, SPEED = range(5)


class PoseErrors:
    """Task-masked pose error between realised and requested poses, vectorised."""

    def __init__(self, task_mask) -> None:
        mask = list(task_mask)
        self.pos_axes = [i for i in mask if i < 3]
        self.rot_axes = [i - 3 for i in mask if i >= 3]

    def position(self, p, p_req) -> np.ndarray:
        return row_norm((p - p_req)[:, self.pos_axes])

    def orientation(self, rot, rot_req) -> np.ndarray:
        if len(self.rot_axes) == 3:
            return rotation_angle(rot_req, rot)
        if self.rot_axes:
            vec = rotation_vector(rot_req @ np.transpose(rot, (0, 2, 1)))
            return row_norm(vec[:, self.rot_axes])
        return np.zeros(rot.shape[0])

    def __call__(self, p, rot, p_req, rot_req) -> tuple[np.ndarray, np.ndarray]:
        return self.position(p, p_req), self.orientation(rot, rot_req)


class Checker:
    """Everything the measure needs of the requested motion: robot, frame, path, time law.

    ``s_of_t(t) -> s`` is the requested time law (absolute time from the start of the motion),
    ``s_dot(t)`` its rate; ``peak_speed`` the requested peak tool speed (m/s).
    """

    def __init__(self, robot, frame, path, errors: PoseErrors,
                 s_of_t: Callable[[np.ndarray], np.ndarray],
                 s_dot: Callable[[np.ndarray], np.ndarray], duration: float) -> None:
        self.robot, self.frame, self.path, self.errors = robot, frame, path, errors
        self.s_of_t, self.s_dot, self.duration = s_of_t, s_dot, float(duration)
        axes = errors.pos_axes
        self.extent = max(path.total_extent, 1e-300)
        self._inner = path.boundaries[1:-1]  # interior segment boundaries
        self._inner_pos = path.positions(self._inner)[:, axes] if self._inner.size else None
        self._closed_form = path.table.closed_form(axes)
        t = np.linspace(0.0, self.duration, 4001)
        self.peak_speed = float(np.max(self.requested_speed(t))) if len(axes) else 0.0

    def requested_speed(self, t: np.ndarray) -> np.ndarray:
        """Requested tool speed (m/s) at absolute times t (0 outside the time law)."""
        t = np.asarray(t, dtype=float)
        tangent = self.path.tangents(self.s_of_t(t))[:, self.errors.pos_axes]
        speed = row_norm(tangent) * self.s_dot(t)
        return np.where((t >= 0.0) & (t <= self.duration), np.abs(speed), 0.0)

    def nearest(self, x: np.ndarray, sigma0: np.ndarray, lo: np.ndarray,
                hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sigma*, distance) of the path point nearest to positions x (m, 3) near the guess
        sigma0: within [lo, hi] (the knots' neighbourhood), widened to every path point that
        can be nearer than the guess itself."""
        path, axes = self.path, self.errors.pos_axes
        xa = x[:, axes]
        sig = np.minimum(np.maximum(sigma0, 0.0), 1.0)
        diff = xa - path.positions(sig)[:, axes]
        best_d = row_norm(diff)
        best_s = sig
        # every path point nearer than the guess lies within twice the guess's distance of
        # it along the path: widen the knots' neighbourhood to that
        w = NEIGHBOURHOOD * best_d / self.extent
        lo = np.maximum(np.minimum(lo, sig - w), 0.0)
        hi = np.minimum(np.maximum(hi, sig + w), 1.0)
        if self._closed_form:
            best_s, best_d = self._nearest_closed(x, lo, hi, sig, best_s, best_d)
        else:
            best_s, best_d = self._nearest_steps(xa, lo, hi, sig, diff, best_s, best_d)
        if self._inner.size:  # segment boundaries (corners) in the neighbourhood
            inner = (self._inner[None, :] > lo[:, None]) & (self._inner[None, :] < hi[:, None])
            if np.any(inner):
                d = np.linalg.norm(xa[:, None, :] - self._inner_pos[None, :, :], axis=2)
                d = np.where(inner, d, np.inf)
                j = np.argmin(d, axis=1)
                dj = d[np.arange(len(j)), j]
                better = dj < best_d
                best_s = np.where(better, self._inner[j], best_s)
                best_d = np.where(better, dj, best_d)
        return best_s, best_d

    def _nearest_closed(self, x, lo, hi, sig, best_s, best_d):
        """Exact nearest point on the segments of the guess and of the neighbourhood's ends
        (closed forms of :meth:`PathTable.nearest_u`), each clipped to the neighbourhood."""
        path, axes = self.path, self.errors.pos_axes
        b, n = path.boundaries, path.n_segments
        m = len(sig)
        if n == 1:  # one segment: the guess's is the neighbourhood's, u is s
            k, xs, u_lo, u_hi, a, width = np.zeros(m, dtype=int), x, lo, hi, 0.0, 1.0
            who = np.arange(m)
        else:
            seg = [np.minimum(np.maximum(np.searchsorted(b, v, side="right") - 1, 0), n - 1)
                   for v in (sig, lo, hi)]
            # the guess's segment for every point; the neighbourhood ends' only where theirs
            # is another one
            pick = [np.ones(m, dtype=bool), seg[1] != seg[0],
                    (seg[2] != seg[0]) & (seg[2] != seg[1])]
            who = np.concatenate([np.flatnonzero(p) for p in pick])
            k = np.concatenate([sg[p] for sg, p in zip(seg, pick, strict=True)])
            xs = x[who]
            a, width = b[k], b[k + 1] - b[k]
            u_lo = np.minimum(np.maximum((lo[who] - a) / width, 0.0), 1.0)
            u_hi = np.minimum(np.maximum((hi[who] - a) / width, 0.0), 1.0)
        u = path.table.nearest_u(k, xs, axes, u_lo, u_hi)
        cand = a + width * u
        diff = (xs - path.table.position(k, u))[:, axes]
        d = row_norm(diff)
        # per point, the nearest of its candidates (the guess's segment first: a tie keeps it)
        dj = np.full(m, np.inf)
        np.minimum.at(dj, who, d)
        first = np.full(m, len(who))
        hit = d <= dj[who]
        np.minimum.at(first, who[hit], np.flatnonzero(hit))
        sj = cand[first]
        better = dj < best_d  # strictly: a tie keeps the guess
        return np.where(better, sj, best_s), np.where(better, dj, best_d)

    def _nearest_steps(self, xa, lo, hi, sig, diff, best_s, best_d):
        """Gauss-Newton steps ``sigma += (x - P) . P' / |P'|^2`` from the guess, clipped to
        the neighbourhood (an arc whose distance counts only some position axes)."""
        path, axes = self.path, self.errors.pos_axes
        tangent = path.tangents(sig)[:, axes]
        for _ in range(NEAREST_STEPS):
            tt = row_dot(tangent, tangent)
            delta = row_dot(diff, tangent) / np.maximum(tt, 1e-300)
            delta[tt <= 1e-24] = 0.0  # a pure re-orientation: the position does not move
            new = np.minimum(np.maximum(sig + delta, lo), hi)
            if np.all(np.abs(new - sig) <= 1e-15):
                break
            sig = new
            pos, tangent = path.position_tangent(sig)
            pos, tangent = pos[:, axes], tangent[:, axes]
            diff = xa - pos
            d = row_norm(diff)
            better = d < best_d  # strictly: a tie keeps the point nearer the guess
            best_s = np.where(better, sig, best_s)
            best_d = np.where(better, d, best_d)
        return best_s, best_d

    def errors_at(self, trajs, cuts: np.ndarray, t: np.ndarray, offsets: np.ndarray,
                  sigma0: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  channels: int) -> tuple[np.ndarray, np.ndarray]:
        """The first ``channels`` error channels (m, channels) at trajectory times t, and
        sigma* (m,): path position, path orientation, timing position, timing orientation,
        speed. The samples ``cuts[j]:cuts[j + 1]`` are times of ``trajs[j]``, whose t = 0 is
        at ``offsets[j]`` on the requested time law (several trajectories measured at once).
        """
        q = _evaluate(trajs, cuts, t, 0)
        if channels > SPEED:
            p, rot, jac = self.robot.fk_jacobians(q, self.frame)
        else:
            p, rot = self.robot.fk_many(q, self.frame)
        sig, dist = self.nearest(p, sigma0, lo, hi)
        err = self.errors
        out = np.zeros((len(t), channels))
        out[:, PATH_POS] = dist
        oriented = bool(err.rot_axes)
        if oriented:
            out[:, PATH_ORI] = err.orientation(rot, self.path.rotations_at(sig))
        if channels > TIME_POS:
            t_law = t + (offsets[0] if len(trajs) == 1 else np.repeat(offsets, np.diff(cuts)))
            s_law = self.s_of_t(t_law)
            out[:, TIME_POS] = err.position(p, self.path.positions(s_law))
            if channels > TIME_ORI and oriented:
                out[:, TIME_ORI] = err.orientation(rot, self.path.rotations_at(s_law))
            if channels > SPEED:
                v = np.einsum("mij,mj->mi", jac[:, :3, :],
                              _evaluate(trajs, cuts, t, 1))[:, err.pos_axes]
                real = row_norm(v)
                out[:, SPEED] = (np.abs(real - self.requested_speed(t_law))
                                 / max(self.peak_speed, 1e-300))
        return out, sig


def _evaluate(trajs, cuts: np.ndarray, t: np.ndarray, derivative: int) -> np.ndarray:
    """A derivative of ``trajs[j]`` at the times ``t[cuts[j]:cuts[j + 1]]``, (m, dof)."""
    if len(trajs) == 1:
        return trajs[0].evaluate(t, derivative)
    out = np.empty((len(t), trajs[0].dof))
    for traj, a, b in zip(trajs, cuts[:-1], cuts[1:], strict=True):
        if b > a:
            out[a:b] = traj.evaluate(t[a:b], derivative)
    return out
