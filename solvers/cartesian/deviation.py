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

The error channels at given times (and the nearest point) are
:meth:`solvers.cartesian.checker.Checker.errors_at`; this module samples them densely and
reports their maxima. Maxima are **upper bounds**, not samples: every local maximum of each
error on the dense sample is refined by safeguarded successive parabolic interpolation (a
golden-section step whenever the parabola's vertex leaves the bracket), so a denser sample
does not find more than is reported; a maximum that is still moving after the rounds (a
kink, where the nearest path point switches between two stretches of the path near a corner,
a phase switch of the time law, or a jump) is reported as a Lipschitz bound on its bracket
rather than as its best sample.

:func:`measure_many` measures several trajectories in one pass (each gets the figures it
gets alone); :mod:`solvers.cartesian.together` runs the methods' searches side by side and
measures what they ask for with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.cartesian.checker import PATH_ORI, PATH_POS, SPEED, TIME_ORI, TIME_POS, Checker

#: refinement rounds of every local maximum (search / reported figure)
REFINE_ROUNDS = 1
REPORT_REFINE_ROUNDS = 5
#: a local maximum is refined no further once the parabola through its bracket promises less
#: than this fraction of its value
CONVERGED = 1e-11
#: margin on the secant slope of a maximum that did not converge (:func:`_unconverged_bound`)
SLOPE_MARGIN = 2.0
_GOLDEN = 0.3819660112501051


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


@dataclass(frozen=True)
class Job:
    """One trajectory to measure (the arguments of :func:`measure`)."""

    traj: object
    knot_t: np.ndarray
    knot_s: np.ndarray
    offset: float = 0.0
    same_parameter: bool = True
    intervals: np.ndarray | None = None
    per_interval: int = 16


@dataclass(frozen=True)
class Settings:
    """How to measure (the keywords of :func:`measure`); jobs with the same settings can be
    measured together (:func:`measure_many`)."""

    rounds: int = REFINE_ROUNDS
    timing: bool = True
    speed: bool = False
    decide: Tolerance | None = None
    bound: bool = False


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
    job = Job(traj, knot_t, knot_s, offset, same_parameter, intervals, per_interval)
    return measure_many(checker, [job], Settings(rounds, timing, speed, decide, bound))[0]


def measure_many(checker: Checker, jobs: list[Job], settings: Settings) -> list[Measure]:
    """:func:`measure` of several trajectories at once, each getting the figures it would
    get alone: their samples go through one evaluation of the error channels per refinement
    round (:meth:`Checker.errors_at`), so its fixed cost is paid once a round rather than
    once a trajectory (the reported figures of every method of a Plan, measured together).
    """
    rounds, decide = settings.rounds, settings.decide
    knots_t = [np.asarray(j.knot_t, dtype=float) for j in jobs]
    knots_s = [np.asarray(j.knot_s, dtype=float) for j in jobs]
    which = [np.arange(len(kt) - 1) if j.intervals is None
             else np.asarray(j.intervals, dtype=int) for j, kt in zip(jobs, knots_t,
                                                                      strict=True)]
    counts = np.array([len(w) for w in which])
    first = np.concatenate([[0], np.cumsum(counts)])  # each job's first interval
    n_int = int(first[-1])
    job_of = np.repeat(np.arange(len(jobs)), counts)  # per interval (grouped by job)

    def at(knots, shift):  # every job's knot ``interval + shift`` (clipped), per interval
        return np.concatenate([k[np.clip(w + shift, 0, len(k) - 1)]
                               for k, w in zip(knots, which, strict=True)])

    t_start, t_end, s_start, s_end = at(knots_t, 0), at(knots_t, 1), at(knots_s, 0), at(knots_s, 1)
    # the nearest-point neighbourhood: the knot interval and its two neighbours
    lo_s, hi_s = at(knots_s, -1), at(knots_s, 2)
    offsets = np.array([float(j.offset) for j in jobs])
    same = np.array([bool(j.same_parameter) for j in jobs])
    trajs = [j.traj for j in jobs]
    # samples per interval, both ends included: each job's own; rows of m, those of the jobs
    # with fewer padded at the interval's end (not evaluated, -inf)
    per_job = np.array([j.per_interval + 1 for j in jobs])
    m = int(per_job.max())
    frac = np.ones((len(jobs), m))
    for j, mj in enumerate(per_job):
        frac[j, :mj] = np.linspace(0.0, 1.0, mj)
    grid = t_start[:, None] + frac[job_of] * (t_end - t_start)[:, None]  # (intervals, m)
    valid = (np.arange(m)[None, :] < per_job[job_of][:, None]).ravel()

    def guess(tt, gi):
        jb = job_of[gi]
        on_law = checker.s_of_t(tt + offsets[jb]) if same.any() else None
        if same.all():
            return on_law
        t0, t1 = t_start[gi], t_end[gi]
        f = np.where(t1 > t0, (tt - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
        between = s_start[gi] + np.clip(f, 0.0, 1.0) * (s_end[gi] - s_start[gi])
        return between if on_law is None else np.where(same[jb], on_law, between)

    def evaluate(tt, gi):  # gi: intervals, grouped by job (ascending)
        cuts = np.searchsorted(job_of[gi], np.arange(len(jobs) + 1))
        return checker.errors_at(trajs, cuts, tt, offsets, guess(tt, gi), lo_s[gi],
                                 hi_s[gi], channels)

    channels = SPEED + 1 if settings.speed else (TIME_ORI + 1 if settings.timing
                                                 else PATH_ORI + 1)
    vals_v, sig_v = evaluate(grid.ravel()[valid], np.repeat(np.arange(n_int), m)[valid])
    vals = np.full((n_int * m, vals_v.shape[1]), -np.inf)  # padding: never a maximum
    vals[valid] = vals_v
    sig = np.zeros(n_int * m)
    sig[valid] = sig_v
    count = counts * per_job  # samples per job
    n_ch = vals.shape[1]
    best = vals.copy()  # per sample, per channel: best value of its refinement
    best_sig = sig.copy()
    # local maxima per interval (both interval ends included), every channel
    v3 = vals.reshape(n_int, m, n_ch)
    left = np.concatenate([np.full((n_int, 1, n_ch), -np.inf), v3[:, :-1]], axis=1)
    right = np.concatenate([v3[:, 1:], np.full((n_int, 1, n_ch), -np.inf)], axis=1)
    peak = (v3 >= left) & (v3 >= right) & (v3 > 0.0)
    top = v3.max(axis=1, keepdims=True)
    peak &= v3 >= 0.5 * top  # lower local maxima cannot decide the interval's figure
    if decide is None:  # nor those below half the channel's largest: the reported figure
        job_top = np.empty_like(top)
        for j in range(len(jobs)):
            part = slice(first[j], first[j + 1])
            job_top[part] = top[part].max(axis=0, keepdims=True)
        peak &= v3 >= 0.5 * job_top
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
        tg = grid  # (intervals, m)
        b = tg[iv, jv]
        a = tg[iv, np.maximum(jv - 1, 0)]
        c = tg[iv, np.minimum(jv + 1, m - 1)]
        fb = v3[iv, jv, cv]
        fa = np.where(jv > 0, v3[iv, np.maximum(jv - 1, 0), cv], -np.inf)
        fc = np.where(jv < m - 1, v3[iv, np.minimum(jv + 1, m - 1), cv], -np.inf)
        sb = sig.reshape(n_int, m)[iv, jv]
        live = np.ones(iv.size, dtype=bool)  # maxima still being refined
        for _ in range(rounds):
            x, gain = _next_point(a, b, c, fa, fb, fc)
            # converged: the parabola through the bracket (its vertex inside it) promises
            # less than CONVERGED of the value (a kink or a jump keeps promising more)
            live &= ~(gain <= CONVERGED * np.abs(fb))
            if not np.any(live):
                break
            sel = np.flatnonzero(live)
            fx_sel, sx_sel = evaluate(x[sel], iv[sel])
            count = count + np.bincount(job_of[iv[sel]], minlength=len(jobs))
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
        if settings.bound:  # the reported figure: a maximum still moving is bounded
            fb = np.maximum(fb, _unconverged_bound(a, b, c, fa, fb, fc, live))
        flat = iv * m + jv
        np.maximum.at(best, (flat, cv), fb)
        upd = cv == PATH_POS
        best_sig[flat[upd]] = sb[upd]
    per = np.zeros((n_int, SPEED + 1))
    per[:, :n_ch] = best.reshape(n_int, m, n_ch).max(axis=1)
    out = []
    for j, (kt, w) in enumerate(zip(knots_t, which, strict=True)):
        part = slice(first[j], first[j + 1])
        full = np.zeros((len(kt) - 1, SPEED + 1))
        full[w] = per[part]
        mine = per[part]
        i_max = int(np.argmax(best[first[j] * m:first[j + 1] * m, PATH_POS])) + first[j] * m
        out.append(Measure(full[:, PATH_POS], full[:, PATH_ORI], full[:, TIME_POS],
                           float(mine[:, PATH_POS].max()), float(mine[:, PATH_ORI].max()),
                           float(best_sig[i_max]), float(mine[:, TIME_POS].max()),
                           float(mine[:, TIME_ORI].max()), float(mine[:, SPEED].max()),
                           int(count[j])))
    return out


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
        # the parabola f(x) = fb + beta (x - b) + gamma (x - b)^2 from divided differences:
        # its vertex at b - beta / (2 gamma), where it is fb - beta^2 / (4 gamma)
        d1 = (fb - fa) / (b - a)
        gamma = ((fc - fb) / (c - b) - d1) / (c - a)
        beta = d1 + gamma * (b - a)
        x = b - beta / (2.0 * gamma)
        gain = -beta * beta / (4.0 * gamma)
    width = c - a
    ok = np.isfinite(x) & (x > a + 1e-3 * width) & (x < c - 1e-3 * width) \
        & (np.abs(x - b) > 1e-6 * width)
    golden = np.where(c - b > b - a, b + _GOLDEN * (c - b), b - _GOLDEN * (b - a))
    inside = np.isfinite(x) & (x >= a) & (x <= c) & (gamma < 0.0)
    return np.where(ok, x, golden), np.where(inside & np.isfinite(gain), gain, np.inf)
