"""Dense forward-kinematics check of a joint trajectory against the requested Cartesian one.

Two measures (textbook §5), kept apart as ISO 9283 keeps path accuracy apart from path
velocity accuracy:

- **path deviation**: at a trajectory time t, the distance from the realised tool position
  ``p(t) = FK(q(t))`` to the nearest point ``P(sigma*)`` of the requested path, sigma* looked
  for in a neighbourhood of the same-parameter point (the knot interval of t and its two
  neighbours, so a path passing near itself cannot hide an error), and the rotation angle from
  the requested orientation at sigma* to the realised one. This is what the tolerance bounds.
- **timing deviation**: the pose error at the same path parameter ``s(t)`` of the requested time
  law, and the tool speed's largest deviation from the requested speed ``|P'(s)| s_dot``,
  relative to the requested peak speed.

Position errors use the task's position axes, orientation errors the controlled rotation axes
(the rotation angle with all three, the norm of the controlled rotation-vector components
otherwise: SCARA yaw; 0 for the planar arm).

The nearest point: in closed form on the segments of the guess and of the neighbourhood's two
ends, each clipped to the neighbourhood (a line's projection; an arc's angle about its centre,
when all three position axes count), with the path's segment boundaries in it as further
candidates; otherwise (an arc seen through some position axes only) Gauss-Newton steps
``sigma += (x - P) . P' / |P'|^2`` from the same-parameter guess. Every candidate is a point of
the path, so the distance found is never below the true one. Maxima are **upper bounds**,
not samples: every local maximum of each error on the dense sample is refined by safeguarded
successive parabolic interpolation (a golden-section step whenever the parabola's vertex
leaves the bracket), so a denser sample does not find more than is reported; a maximum
that is still moving after the rounds (a kink, where the nearest path point switches between
two stretches of the path near a corner, a phase switch of the time law, or a jump) is
reported as a Lipschitz bound on its bracket rather than as its best sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from solvers.cartesian.orientation import rotation_angle, rotation_vector

#: Gauss-Newton steps of the nearest-point search (at most; a line needs one)
NEAREST_STEPS = 3
#: half-width of the nearest-point neighbourhood, in multiples of the distance to the guess
#: along the path (2 covers every nearer point of a straight path; a margin for curvature)
NEIGHBOURHOOD = 3.0
#: refinement rounds of every local maximum (search / reported figure)
REFINE_ROUNDS = 1
REPORT_REFINE_ROUNDS = 5
#: a local maximum is refined no further once the parabola through its bracket promises less
#: than this fraction of its value
CONVERGED = 1e-11
#: margin on the secant slope of a maximum that did not converge (:func:`_unconverged_bound`)
SLOPE_MARGIN = 2.0
_GOLDEN = 0.3819660112501051

# error channels
PATH_POS, PATH_ORI, TIME_POS, TIME_ORI, SPEED = range(5)


@dataclass(frozen=True)
class Tolerance:
    """What the knot search holds: path position (m), orientation (rad), optional timing (m)."""

    position: float
    orientation: float
    timing: float = 0.0  # 0: the timing deviation is not bounded

    def score(self, pos, ori, timing):
        """max of the ratios to the tolerances (<= 1: within); arrays or floats."""
        out = np.maximum(np.asarray(pos) / self.position, np.asarray(ori) / self.orientation)
        if self.timing > 0.0:
            out = np.maximum(out, np.asarray(timing) / self.timing)
        return out


@dataclass
class Measure:
    """Refined maxima of the errors, per knot interval and overall."""

    interval_position: np.ndarray  # (k - 1,), m, path deviation
    interval_orientation: np.ndarray  # (k - 1,), rad, path deviation
    interval_timing: np.ndarray  # (k - 1,), m, same-parameter position error
    max_position: float
    max_orientation: float
    s_of_max: float  # path parameter of the largest path position deviation
    timing_position: float
    timing_orientation: float
    speed_deviation: float  # relative; 0 when not measured
    samples: int  # evaluations of the trajectory (dense sample + refinement)

    def score(self, tol: Tolerance) -> float:
        return float(tol.score(self.max_position, self.max_orientation, self.timing_position))

    def interval_scores(self, tol: Tolerance) -> np.ndarray:
        return tol.score(self.interval_position, self.interval_orientation,
                         self.interval_timing)

    @classmethod
    def failed(cls, intervals: int) -> Measure:
        inf = np.full(intervals, np.inf)
        return cls(inf, inf, inf, np.inf, np.inf, 0.0, np.inf, np.inf, np.inf, 0)


class PoseErrors:
    """Task-masked pose error between realised and requested poses, vectorised."""

    def __init__(self, task_mask) -> None:
        mask = list(task_mask)
        self.pos_axes = [i for i in mask if i < 3]
        self.rot_axes = [i - 3 for i in mask if i >= 3]

    def position(self, p, p_req) -> np.ndarray:
        return np.linalg.norm((p - p_req)[:, self.pos_axes], axis=1)

    def orientation(self, rot, rot_req) -> np.ndarray:
        if len(self.rot_axes) == 3:
            return rotation_angle(rot_req, rot)
        if self.rot_axes:
            vec = rotation_vector(rot_req @ np.transpose(rot, (0, 2, 1)))
            return np.linalg.norm(vec[:, self.rot_axes], axis=1)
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
        speed = np.linalg.norm(tangent, axis=1) * self.s_dot(t)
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
        best_d = np.sqrt((diff * diff).sum(axis=1))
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
        d = np.sqrt((diff * diff).sum(axis=1))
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
            tt = (tangent * tangent).sum(axis=1)
            delta = (diff * tangent).sum(axis=1) / np.maximum(tt, 1e-300)
            delta[tt <= 1e-24] = 0.0  # a pure re-orientation: the position does not move
            new = np.minimum(np.maximum(sig + delta, lo), hi)
            if np.all(np.abs(new - sig) <= 1e-15):
                break
            sig = new
            pos, tangent = path.position_tangent(sig)
            pos, tangent = pos[:, axes], tangent[:, axes]
            diff = xa - pos
            d = np.sqrt((diff * diff).sum(axis=1))
            better = d < best_d  # strictly: a tie keeps the point nearer the guess
            best_s = np.where(better, sig, best_s)
            best_d = np.where(better, d, best_d)
        return best_s, best_d

    def errors_at(self, traj, t: np.ndarray, offset: float, sigma0: np.ndarray,
                  lo: np.ndarray, hi: np.ndarray, channels: int) -> tuple[np.ndarray, np.ndarray]:
        """The first ``channels`` error channels (m, channels) at trajectory times t, and
        sigma* (m,): path position, path orientation, timing position, timing orientation,
        speed."""
        q = traj.evaluate(t)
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
            s_law = self.s_of_t(t + offset)
            out[:, TIME_POS] = err.position(p, self.path.positions(s_law))
            if channels > TIME_ORI and oriented:
                out[:, TIME_ORI] = err.orientation(rot, self.path.rotations_at(s_law))
        if channels > SPEED:
            v = np.einsum("mij,mj->mi", jac[:, :3, :], traj.evaluate(t, 1))[:, err.pos_axes]
            real = np.linalg.norm(v, axis=1)
            out[:, SPEED] = (np.abs(real - self.requested_speed(t + offset))
                             / max(self.peak_speed, 1e-300))
        return out, sig


def interval_times(knot_t: np.ndarray, per_interval: int) -> np.ndarray:
    """(k - 1, per_interval + 1) sample times, both ends of every interval included."""
    frac = np.linspace(0.0, 1.0, per_interval + 1)
    return knot_t[:-1, None] + frac[None, :] * np.diff(knot_t)[:, None]


def measure(checker: Checker, traj, knot_t: np.ndarray, knot_s: np.ndarray, *,
            offset: float = 0.0, same_parameter: bool = True, per_interval: int = 16,
            rounds: int = REFINE_ROUNDS, intervals: np.ndarray | None = None,
            timing: bool = True, speed: bool = False,
            decide: Tolerance | None = None, bound: bool = False) -> Measure:
    """Refined maxima of the errors of ``traj`` between its knot times ``knot_t`` (k,).

    knot_s : (k,) path parameters of the knots. offset : absolute time of ``traj``'s t = 0 on
    the requested time law. same_parameter : True when ``traj`` follows the time law (the
    nearest-point search starts at s(t)); False for a method that re-timed the knots (it starts
    at the path parameter interpolated between the knots' times). intervals : the knot
    intervals to measure (default all; the others report 0). timing : also measure the timing
    deviation; speed : and the speed deviation (needs Jacobians; the reported figure only).
    decide : when the measure only decides pass or fail against this tolerance (the knot
    search), only the local maxima that can reach it (sampled at 0.8 of it or more) are
    refined, in the intervals whose sample does not already exceed it; the others stay
    sampled figures (well below the tolerance, or already over it). Without it (the
    reported figure) the local maxima below half of their channel's largest sample are not
    refined either: they cannot decide the maximum, and their intervals keep sampled figures.
    bound : (the reported figure) a local maximum whose refinement has not converged after
    ``rounds`` (a kink or a jump) counts with a Lipschitz bound on its bracket
    (:func:`_unconverged_bound`) instead of its best sample. Converged maxima (the parabola
    through the bracket promising less than :data:`CONVERGED` of the value) stop early.
    """
    knot_t = np.asarray(knot_t, dtype=float)
    knot_s = np.asarray(knot_s, dtype=float)
    k = len(knot_t)
    which = np.arange(k - 1) if intervals is None else np.asarray(intervals, dtype=int)
    grid = interval_times(knot_t, per_interval)[which]
    owner = np.repeat(which, per_interval + 1)
    t = grid.ravel()

    lo_s = knot_s[np.maximum(owner - 1, 0)]
    hi_s = knot_s[np.minimum(owner + 2, k - 1)]

    def guess(tt, own):
        if same_parameter:
            return checker.s_of_t(tt + offset)
        ta, tb = knot_t[own], knot_t[own + 1]
        f = np.where(tb > ta, (tt - ta) / np.where(tb > ta, tb - ta, 1.0), 0.0)
        return knot_s[own] + np.clip(f, 0.0, 1.0) * (knot_s[own + 1] - knot_s[own])

    def evaluate(tt, own):
        lo, hi = knot_s[np.maximum(own - 1, 0)], knot_s[np.minimum(own + 2, k - 1)]
        return checker.errors_at(traj, tt, offset, guess(tt, own), lo, hi, channels)

    channels = SPEED + 1 if speed else (TIME_ORI + 1 if timing else PATH_ORI + 1)
    vals, sig = checker.errors_at(traj, t, offset, guess(t, owner), lo_s, hi_s, channels)
    count = t.size
    n_ch = vals.shape[1]
    best = vals.copy()  # per sample, per channel: best value of its refinement
    best_sig = sig.copy()
    # local maxima per interval (both interval ends included), every channel
    m = per_interval + 1
    v3 = vals.reshape(len(which), m, n_ch)
    left = np.concatenate([np.full((len(which), 1, n_ch), -np.inf), v3[:, :-1]], axis=1)
    right = np.concatenate([v3[:, 1:], np.full((len(which), 1, n_ch), -np.inf)], axis=1)
    peak = (v3 >= left) & (v3 >= right) & (v3 > 0.0)
    top = v3.max(axis=1, keepdims=True)
    peak &= v3 >= 0.5 * top  # lower local maxima cannot decide the interval's figure
    if decide is None:  # nor those below half the channel's largest: the reported figure
        peak &= v3 >= 0.5 * top.max(axis=0, keepdims=True)
    else:
        limit = np.array([decide.position, decide.orientation,
                          decide.timing if decide.timing > 0 else np.inf, np.inf, np.inf])
        peak &= v3 >= 0.8 * limit[:n_ch]
        # an interval whose sample already exceeds the tolerance fails whatever refinement
        # finds (it only raises values): its figure stays the sampled one
        failed = np.any(v3 > limit[:n_ch], axis=(1, 2))
        peak &= ~failed[:, None, None]
    iv, jv, cv = np.nonzero(peak)
    if iv.size and rounds > 0:
        tg = grid  # (len(which), m)
        b = tg[iv, jv]
        a = tg[iv, np.maximum(jv - 1, 0)]
        c = tg[iv, np.minimum(jv + 1, m - 1)]
        fb = v3[iv, jv, cv]
        fa = np.where(jv > 0, v3[iv, np.maximum(jv - 1, 0), cv], -np.inf)
        fc = np.where(jv < m - 1, v3[iv, np.minimum(jv + 1, m - 1), cv], -np.inf)
        own = which[iv]
        sb = sig.reshape(len(which), m)[iv, jv]
        live = np.ones(iv.size, dtype=bool)  # maxima still being refined
        for _ in range(rounds):
            x, gain = _next_point(a, b, c, fa, fb, fc)
            # converged: the parabola through the bracket (its vertex inside it) promises
            # less than CONVERGED of the value (a kink or a jump keeps promising more)
            live &= ~(gain <= CONVERGED * np.abs(fb))
            if not np.any(live):
                break
            sel = np.flatnonzero(live)
            fx_sel, sx_sel = evaluate(x[sel], own[sel])
            count += sel.size
            fx = fb.copy()
            fx[sel] = fx_sel[np.arange(sel.size), cv[sel]]
            sx = sb.copy()
            sx[sel] = sx_sel
            up = live & (fx > fb)
            lft = live & (x < b)
            dn = live & ~up  # the new point is worse: it becomes a bracket end
            # new bracket: the better point in the middle
            a, c, fa, fc = (np.where(up & lft, a, np.where(up, b, np.where(dn & lft, x, a))),
                            np.where(up & lft, b, np.where(up, c, np.where(dn & ~lft, x, c))),
                            np.where(up & lft, fa, np.where(up, fb, np.where(dn & lft, fx, fa))),
                            np.where(up & lft, fb, np.where(up, fc, np.where(dn & ~lft, fx,
                                                                              fc))))
            b, fb = np.where(up, x, b), np.where(up, fx, fb)
            sb = np.where(up & (cv == PATH_POS), sx, sb)
        if bound:  # the reported figure: a maximum still moving is bounded
            fb = np.maximum(fb, _unconverged_bound(a, b, c, fa, fb, fc, live))
        flat = iv * m + jv
        np.maximum.at(best, (flat, cv), fb)
        upd = cv == PATH_POS
        best_sig[flat[upd]] = sb[upd]
    per = np.zeros((len(which), SPEED + 1))
    per[:, :n_ch] = best.reshape(len(which), m, n_ch).max(axis=1)
    full = np.zeros((k - 1, SPEED + 1))
    full[which] = per
    i_max = int(np.argmax(best[:, PATH_POS]))
    return Measure(full[:, PATH_POS], full[:, PATH_ORI], full[:, TIME_POS],
                   float(per[:, PATH_POS].max()), float(per[:, PATH_ORI].max()),
                   float(best_sig[i_max]), float(per[:, TIME_POS].max()),
                   float(per[:, TIME_ORI].max()),
                   float(per[:, SPEED].max()), count)


def _unconverged_bound(a, b, c, fa, fb, fc, live):
    """For the interior maxima whose refinement has not converged (``live``, and the bracket
    still promising more than :data:`CONVERGED`), a bound of the function on their bracket:
    a kink (the nearest path point switching between two stretches of the path near a
    corner, a phase switch of the time law) or a jump is approached only linearly by the
    steps. With L the steeper of the two secants from the middle point times
    :data:`SLOPE_MARGIN`, f <= (fa + fc + L (c - a)) / 2 on the bracket (L bounds the slope
    on both sides of a kink; across a jump it is the jump over the distance, so the bound
    covers the jump too). Maxima at an interval end (a knot, sampled by both intervals) and
    converged ones keep fb."""
    _, gain = _next_point(a, b, c, fa, fb, fc)
    live = live & ~(gain <= CONVERGED * np.abs(fb)) & np.isfinite(fa) & np.isfinite(fc)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.maximum(np.abs(fb - fa) / (b - a), np.abs(fc - fb) / (c - b))
        bound = 0.5 * (fa + fc + SLOPE_MARGIN * slope * (c - a))
    return np.where(live & np.isfinite(bound), np.maximum(bound, fb), fb)


def _next_point(a, b, c, fa, fb, fc):
    """(x, gain): the vertex of the parabola through the bracket (a, b, c), or a
    golden-section point of its larger side when the vertex is undefined or not strictly
    inside; gain: the parabola's vertex value above fb where the vertex is inside the bracket
    and the parabola opens downwards, inf otherwise."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        p = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
        q = 2.0 * ((b - a) * (fb - fc) - (b - c) * (fb - fa))
        x = b - p / q
        # the parabola f(x) = fb + beta (x - b) + gamma (x - b)^2 from divided differences;
        # its vertex value is fb - beta^2 / (4 gamma)
        d1 = (fb - fa) / (b - a)
        gamma = ((fc - fb) / (c - b) - d1) / (c - a)
        beta = d1 + gamma * (b - a)
        gain = -beta * beta / (4.0 * gamma)
    width = c - a
    ok = np.isfinite(x) & (x > a + 1e-3 * width) & (x < c - 1e-3 * width) \
        & (np.abs(x - b) > 1e-6 * width)
    golden = np.where(c - b > b - a, b + _GOLDEN * (c - b), b - _GOLDEN * (b - a))
    inside = np.isfinite(x) & (x >= a) & (x <= c) & (gamma < 0.0)
    return np.where(ok, x, golden), np.where(inside & np.isfinite(gain), gain, np.inf)
