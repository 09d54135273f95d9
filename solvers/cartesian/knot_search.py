"""Knot selection for one method on a Cartesian request (lecture §5, textbook §5).

:func:`solve` chooses the Cartesian knots **for that method** (the path deviation of
joint-linear interpolation shrinks like h^2, that of a C2 spline through the same IK knots like
h^4), runs the method on the IK solutions there, timed by the requested time law, and measures
the result with :mod:`solvers.cartesian.deviation`:

- ``uniform``: the smallest number of equidistant knots (per segment, in proportion to its
  share of the path) that meets the tolerance: counts predicted from the error model
  score ~ C n^-2 until one passes, then bisection, so the count below the answer fails;
- ``adaptive``: from each knot the longest step that still meets the tolerance (a search on the
  step length driven by the error model score ~ C h^p, p re-estimated from each good/bad
  bracket; each step checked with the method run on a local window of knots), then a dense
  global re-check that bisects any interval still out of tolerance (Taylor's bounded
  deviation); for a global interpolant (``Method.local_support = None``: the C2 spline) the
  knots are re-placed from whole trials by the error model instead; a uniform count below the
  adaptive one is tried, so adaptive never needs more.

A method that follows another's path (``Method.reuses_knots_of``: the stop-at-every-knot
interpolants follow linear's joint path, TOPPRA re-times the spline, Ruckig passes TOPPRA's
knots) is first tried on that method's knots; where it misses, adaptive knots are re-placed
from the measured interval scores by the error model (:meth:`_KnotSearch.equidistribute`) and
bisected, uniform counts grow from that method's. A method that re-times the knots or leaves
them has no meaningful local window: its knots come from bisection and uniform counts, the
fewer wins. The trials themselves (a method run on knots and measured) are
:mod:`solvers.cartesian.knot_trials`.

Search limits: at most :data:`MAX_KNOTS` knots and
:data:`~solvers.cartesian.knot_trials.MAX_SEARCH_SECONDS` per method (at most a quarter of the
remaining deadline); past them, or when more knots stop lowering the error, the best knots
found are returned with ``within_tolerance = False`` and a note.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from solvers.cartesian import deviation as dev
from solvers.cartesian.knot_trials import (
    DEFINITION,
    SEARCH_SAMPLES,
    KnotTrials,
    Trial,
    better,
    knots_for,
)
from solvers.cartesian.reference import REPORT_SAMPLES, CartesianReference
from solvers.method import Method
from solvers.methods import METHODS
from solvers.problem import Diagnostic, Problem, Solution, SolverError
from solvers.result import CartesianDeviation

#: most knots any method gets (the search stops there and reports the best it found)
MAX_KNOTS = 2000
#: adaptive step search: score aimed at by the error model, relative resolution of the step
#: length (stop when good and bad steps are this close), most trials after the first success
STEP_TARGET = 0.97
#: lower edge of the accepted band of a step checked on a local window (:meth:`greedy`)
WINDOW_BAND = 0.9
STEP_RESOLUTION = 0.02
STEP_TRIALS = 8
#: a knot-count search stops early when its score has not fallen below STALL_FACTOR x its
#: best for STALL_ROUNDS rounds in a row
STALL_FACTOR = 0.9
STALL_ROUNDS = 3
#: whole trials of the sweep (:meth:`_KnotSearch.sweep`) at most, and trials after which a
#: step that still misses the band is searched alone
MAX_SWEEPS = 64
SWEEP_RETRIES = 3
#: integration steps of a path-following method: 16, 32, ... up to this
MAX_STEPS = 4096


def solve(method: Method, problem: Problem) -> tuple[Solution, CartesianDeviation]:
    """Choose knots for ``method`` on the Cartesian request of ``problem``, run it, measure."""
    ref: CartesianReference = problem.cartesian
    if not ref.planned:
        raise SolverError("NOT_APPLICABLE", "orientation interpolation matrix_diagnostic "
                          "is a diagnostic only (its matrices are not rotations): no "
                          "motion is planned; see matrix_interpolation_orthonormality_error",
                          not_applicable=True)
    if method.cartesian_knots == "integrate":
        return _integrate(method, problem, ref)
    search = _KnotSearch(ref, method, problem)
    solution, deviation, knots = search.run(ref.request.knot_placement,
                                            ref.chosen.get(method.reuses_knots_of))
    ref.chosen[method.name] = knots
    return solution, deviation


def deviation_of(ref: CartesianReference, m: dev.Measure, knots: int) -> CartesianDeviation:
    return CartesianDeviation(m.max_position, m.max_orientation,
                              m.score(ref.tolerance) <= 1.0, knots, m.s_of_max,
                              m.timing_position, m.timing_orientation, m.speed_deviation)


def _deviation_diagnostic(m: dev.Measure, definition: str) -> Diagnostic:
    return Diagnostic(
        "cartesian_deviation",
        [m.max_position, m.max_orientation, m.timing_position, m.timing_orientation,
         m.speed_deviation], "m|rad|m|rad|",
        "path deviation (position m, orientation rad), timing deviation (position m, "
        "orientation rad at the same path parameter of the time law), speed deviation "
        f"(relative to the requested peak speed); {definition}")


def _integrate(method: Method, problem: Problem, ref: CartesianReference):
    """Run a path-following method; with ``steps = 0`` (auto) double the step count from 16
    until the measured deviation meets the tolerance (at most :data:`MAX_STEPS`), keeping the
    best; damping-limited errors (near singularities) stop the doubling early."""
    s_pts = ref.path.boundaries
    knots = knots_for(ref, s_pts, ref.point_t)
    auto = float(problem.options.get("steps", 0)) == 0
    steps = 16 if auto else int(problem.options["steps"])
    tol = ref.tolerance
    best, stale = None, 0
    while True:
        problem.deadline.check()
        opts = {**dict(problem.options), "steps": steps}
        sol = method.solve(replace(problem, knots=knots, options=opts))
        t = sol.trajectory.breaks
        m = dev.measure(ref.checker, sol.trajectory, t, ref.timelaw.s(t),
                        per_interval=SEARCH_SAMPLES // 2, timing=tol.timing > 0.0)
        score = m.score(tol)
        if best is None or score < best[2]:
            stale = 0 if best is None or score < STALL_FACTOR * best[2] else stale + 1
            best = (sol, m, score)
        else:
            stale += 1
        if not auto or best[2] <= 1.0 or steps >= MAX_STEPS or stale >= STALL_ROUNDS:
            break  # (stale: no longer improving, damping - not the step - limits it)
        steps *= 2
    sol = best[0]
    t = sol.trajectory.breaks
    m = dev.measure(ref.checker, sol.trajectory, t, ref.timelaw.s(t),
                    per_interval=SEARCH_SAMPLES, rounds=dev.REPORT_REFINE_ROUNDS, speed=True)
    sol.diagnostics.append(_deviation_diagnostic(
        m, f"dense FK of the integrated trajectory, {SEARCH_SAMPLES} samples per integration "
        "step" + (" (step count chosen for the tolerance)" if auto else "")))
    return sol, deviation_of(ref, m, len(t))


class _KnotSearch(KnotTrials):
    """Knot selection for one method (uniform or adaptive), with dense re-checks."""

    def uniform_knots(self, m: int) -> np.ndarray:
        """About m equidistant intervals over the path, every requested point a knot."""
        b = self.point_s
        parts = []
        for a, c in zip(b[:-1], b[1:], strict=True):
            n = max(1, int(np.ceil(m * (c - a) - 1e-9)))
            parts.append(np.linspace(a, c, n + 1)[:-1])
        return np.concatenate(parts + [[1.0]])

    def uniform(self, limit: int = MAX_KNOTS, start: int = 1) -> Trial | None:
        """Smallest uniform count meeting the tolerance, searched up to ``limit`` knots.

        Counts grow by the error model score ~ C m^-2 (at least by one, at most 4-fold)
        until one passes, then bisection between the last failing and the passing count
        (from ``start`` intervals: a count known to fail, e.g. that of the method whose path
        this one follows). None when ``limit < MAX_KNOTS`` and no count up to it passes.
        """
        m, lo, hi, hi_trial = max(1, start), 0, None, None
        best, stale = np.inf, 0
        if limit < MAX_KNOTS:  # below a count already met: the largest count under it first
            m = max(1, limit - 1)
            while m > 1 and len(self.uniform_knots(m)) > limit:
                m -= 1
            if len(self.uniform_knots(m)) > limit:
                return None
            tr = self.trial(self.uniform_knots(m))
            if tr.score <= 1.0:
                hi, hi_trial = m, tr
                lo = max(0, int(m * 0.7))  # (below it the count is bisected down to a failure)
                while lo > 0 and self._budget_left():
                    tr = self.trial(self.uniform_knots(lo))
                    if tr.score > 1.0:
                        break
                    hi, hi_trial, lo = lo, tr, int(lo * 0.7)
            elif tr.mode == "time_law":
                return None  # the error falls with the count: no fewer knots pass
            else:  # a method that leaves the path: its error need not fall with the count,
                m = max(1, m // 2)  # so counts down to half of it are searched as well
        while hi is None and self._budget_left():
            s = self.uniform_knots(m)
            if len(s) > limit:
                if limit < MAX_KNOTS:
                    return None
                break
            tr = self.trial(s)
            if tr.score <= 1.0:
                hi, hi_trial = m, tr
                break
            lo = m
            if tr.mode == "refused" or len(s) >= MAX_KNOTS:  # more knots will not help
                break
            stale = 0 if tr.score < STALL_FACTOR * best else stale + 1
            best = min(best, tr.score)
            if stale >= STALL_ROUNDS - (tr.mode != "time_law"):  # (as in refine)
                self.stalled = f"more uniform knots stopped helping at {len(s)}"
                break
            grow = np.sqrt(tr.score / STEP_TARGET) if np.isfinite(tr.score) else 2.0
            # the model is trusted up to 4-fold, and only 2-fold for a method that left the
            # requested timing (its error need not follow the knot spacing)
            m = int(min(max(m + 1, np.ceil(m * min(grow, 4.0 if tr.mode == "time_law"
                                                   else 2.0))), MAX_KNOTS))
        if hi is None:
            return None if limit < MAX_KNOTS else self.best
        while hi - lo > 1 and self._budget_left():
            mid = (lo + hi) // 2
            tr = self.trial(self.uniform_knots(mid))
            if tr.score <= 1.0:
                hi, hi_trial = mid, tr
            else:
                lo = mid
        return hi_trial

    # -------------------------------------------------------------- adaptive

    def _longest_step(self, prev: float | None, cur: float, h: float, rest: float,
                      order: float, min_step: float, band: float = STEP_TARGET
                      ) -> tuple[float, float | None, float, float]:
        """Longest step from ``cur`` meeting the tolerance: (good, bad or None, order, the
        score of good; inf when no step met it).

        Every accepted step was checked (score <= 1). The trial lengths come from the error
        model score(h) ~ C h^p (p = ``order``, re-estimated from each bracket): extrapolated
        from one checked step, interpolated in log-log between a good and a bad one, aimed
        at the middle of the band ``[band, 1]``; the search stops at a score in the band,
        when good and bad are within :data:`STEP_RESOLUTION` of each other, or when the
        model says the good step cannot grow by more than that.
        """
        aim = 0.5 * (band + 1.0) if band < STEP_TARGET else STEP_TARGET

        def predict(h0, e0):  # step where the model reaches the aimed score
            if not np.isfinite(e0):
                return 0.5 * h0
            if e0 <= 0.0:
                return 4.0 * h0
            return h0 * (aim / e0) ** (1.0 / order)

        h = min(h, rest)
        e = self._local_score(prev, cur, cur + h)
        good = bad = None
        e_good = e_bad = None
        if e <= 1.0:
            good, e_good = h, e
        else:
            bad, e_bad = h, e
            first_h, first_e, shrinks = h, e, 0
            while good is None:  # shrink until a step meets the tolerance
                if bad <= min_step:
                    return bad, None, order, np.inf
                if shrinks >= STALL_ROUNDS and not e_bad < STALL_FACTOR * first_e:
                    # shorter steps do not help (the method leaves the path whatever the
                    # step): keep the first step, the global re-check bisects if it can
                    return first_h, None, order, np.inf
                shrinks += 1
                trial = float(np.clip(predict(bad, e_bad), bad / 8.0, bad / 1.02))
                trial = max(trial, min(min_step, bad))
                e = self._local_score(prev, cur, cur + trial)
                if e <= 1.0:
                    good, e_good = trial, e
                else:
                    bad, e_bad = trial, e
        for _ in range(STEP_TRIALS):
            if good >= rest or e_good >= band:
                break  # (in the band the model has nothing left to gain)
            if bad is not None and bad <= good * (1.0 + STEP_RESOLUTION):
                break
            if bad is None:  # far below the tolerance: at least double (the model may be
                # wrong there, e.g. first order near a rest point), at most quadruple
                floor = 2.0 * good if e_good < 0.5 else good
                trial = float(np.clip(predict(good, e_good), floor, 4.0 * good))
                if trial <= good * (1.0 + STEP_RESOLUTION):
                    break  # the model says the step is (nearly) as long as it can be
            else:
                if np.isfinite(e_bad) and e_good > 0.0 and e_bad > e_good:
                    # the bracket's own exponent for the step inside it; the model's order
                    # for the next knots stays within 1..4
                    p = float(np.log(e_bad / e_good) / np.log(bad / good))
                    order = float(np.clip(p, 1.0, 4.0))
                    trial = good * (aim / e_good) ** (1.0 / float(np.clip(p, 0.5, 16)))
                else:
                    trial = 0.5 * (good + bad)
                gap = bad - good  # stay inside the bracket, not at its ends
                trial = float(np.clip(trial, good + 0.1 * gap, bad - 0.1 * gap))
            trial = min(trial, rest)
            e = self._local_score(prev, cur, cur + trial)
            if e <= 1.0:
                good, e_good = trial, e
            else:
                bad, e_bad = trial, e
        return good, bad, order, e_good

    def greedy(self) -> np.ndarray:
        """From each knot, the longest step meeting the tolerance (:meth:`_longest_step`),
        each step checked on a local window, for a method whose intervals depend on their
        neighbours (``Method.local_support = 1``). Their guessed neighbours make the window
        an estimate that the whole trial afterwards corrects, so a step is accepted with a
        score in the wider band ``[WINDOW_BAND, 1]``."""
        b = self.point_s
        knots = [0.0]
        prev = None
        h = float(np.min(np.diff(b)))
        min_step = 1.0 / MAX_KNOTS
        order = 2.0
        aim = 0.5 * (WINDOW_BAND + 1.0)
        h_full = None
        for a_seg, b_seg in zip(b[:-1], b[1:], strict=True):
            cur = a_seg
            last = None  # (step, score) of the previous full step in this segment
            while b_seg - cur > 1e-12:
                if not self._budget_left() or len(knots) >= MAX_KNOTS:
                    return np.unique(np.concatenate([knots, self.point_s[self.point_s > cur]]))
                rest = b_seg - cur
                good, bad, order, e_good = self._longest_step(prev, cur, h, rest, order,
                                                              min_step, WINDOW_BAND)
                if good < rest and rest - good < 0.05 * good:  # a sliver would be left
                    # before the point: reach the point in one step if that checks, else
                    # keep the sliver (a step no longer than the rest already failed: do
                    # not try it)
                    if (bad is None or bad > rest) and self._local_score(
                            prev, cur, b_seg) <= 1.0:
                        good = rest
                prev = cur
                cur = b_seg if good >= rest else cur + good
                knots.append(cur)
                if good < rest or h_full is None:  # a step the segment's end did not cut
                    h_full = good
                h = good
                if good < rest and 0.0 < e_good < np.inf:
                    # the next knot's first trial step: where the error model C h^p, its
                    # constant extrapolated from this step and the previous one, reaches
                    # the middle of the accepted band
                    c = e_good / good**order
                    trend = 1.0 if last is None else float(
                        np.clip(c / (last[1] / last[0] ** order), 0.5, 2.0))
                    h = float(np.clip((aim / (c * trend))
                                      ** (1.0 / order), 0.5 * good, 2.0 * good))
                    last = (good, e_good)
            knots[-1] = b_seg
            h = h_full  # the next segment starts from a full step, not the last sliver
        return np.unique(np.array(knots))

    def sweep(self, first: Trial) -> Trial:
        """The greedy steps of :meth:`greedy`, found by whole trials instead of one local
        window per trial step: every interval of a trial is measured at once, so one run of
        the method checks a whole chain of predicted steps.

        From the knots accepted so far (a prefix of the path), each interval of the trial is
        accepted while its score is in the greedy's band ``[STEP_TARGET, 1]`` (or <= 1 when
        it ends at a requested point); the rest of the path is re-placed by the error model
        ``score ~ C h^p``: the first interval that missed gets the step the model gives from
        its own score (interpolated log-log between a good and a bad step once it has both,
        as :meth:`_longest_step` does), the later ones the steps the model gives from the
        constants C of the last trial, interpolated at the middle of each new step. A step
        that misses the band in :data:`SWEEP_RETRIES` trials is searched alone by
        :meth:`_longest_step`. Only for a method whose intervals depend on their two end
        knots alone (``Method.local_support = 0``), so an accepted interval stays as it was
        measured. Ends with a trial in which every interval meets the tolerance, or the best
        knots found when the budget or :data:`MAX_SWEEPS` runs out.
        """
        order = 2.0
        points = self.point_s
        min_step = 1.0 / MAX_KNOTS
        mid = 0.5 * (STEP_TARGET + 1.0)
        history: dict[float, list[tuple[float, float]]] = {}  # start -> [(step, score)]
        fixed: dict[float, float] = {}  # start -> step found by the single-step search
        accepted = 1  # knots of the trial's prefix that are accepted
        tr, last = first, None
        for _ in range(MAX_SWEEPS):
            s, e = tr.s, tr.measure.interval_scores(self.tol)
            if last is not None:
                order = _fitted_order(last, (s, e), order)
            last = (s, e)
            if tr.mode != "time_law" or not np.all(np.isfinite(e)):
                break
            i = accepted - 1
            while i < len(s) - 1:
                ends_at_point = bool(np.any(np.abs(points - s[i + 1]) <= 1e-12))
                h = s[i + 1] - s[i]
                if e[i] <= 1.0 and (e[i] >= STEP_TARGET or ends_at_point
                                    or abs(fixed.get(float(s[i]), -1.0) - h) <= 1e-12):
                    i += 1
                    continue
                history.setdefault(float(s[i]), []).append((h, float(e[i])))
                break
            accepted = i + 1
            if accepted == len(s):
                return tr
            if len(s) >= MAX_KNOTS or not self._budget_left():
                break
            cur = float(s[i])
            rest = float(points[points > cur + 1e-12][0]) - cur
            tried = history[cur]
            if len(tried) >= SWEEP_RETRIES and cur not in fixed:
                prev = float(s[i - 1]) if i > 0 else None
                good, _, order, _ = self._longest_step(prev, cur, tried[-1][0], rest, order,
                                                       min_step)
                fixed[cur] = min(good, rest)
                first_step = fixed[cur]
            else:
                first_step, order = _model_step(tried, mid, order)
                first_step = float(np.clip(first_step, min_step, rest))
                if rest - first_step < 0.05 * first_step:  # no sliver before the point
                    first_step = rest
            knots = list(s[:accepted]) + [cur + first_step]
            c_mid, c_val = 0.5 * (s[:-1] + s[1:]), _model_constants(s, e, order)
            while knots[-1] < 1.0 - 1e-12:
                x = knots[-1]
                nxt = float(points[points > x + 1e-12][0])
                h = first_step if len(knots) == accepted + 1 else knots[-1] - knots[-2]
                for _ in range(2):  # the constant at the middle of the step
                    c = float(np.interp(x + 0.5 * h, c_mid, c_val))
                    h = float(np.clip((mid / c) ** (1.0 / order), 0.5 * h, 2.0 * h))
                knots.append(nxt if nxt - x <= 1.05 * h else x + h)
            tr = self.trial(np.unique(np.array(knots)))
        return tr

    def refine(self, s: np.ndarray, per_interval: int = SEARCH_SAMPLES,
               final: bool = False, checked: Trial | None = None) -> Trial:
        """Dense global re-check; bisect every interval still out of tolerance (Taylor).
        ``checked``: the trial of ``s`` when it was already run."""
        tr = checked if checked is not None else self.trial(s, per_interval, final)
        best, stale = tr.score, 0
        while (tr.score > 1.0 and tr.mode != "refused" and len(tr.s) < MAX_KNOTS
               and self._budget_left()):
            bad = tr.measure.interval_scores(self.tol) > 1.0
            if not np.any(bad):
                break
            mids = 0.5 * (tr.s[:-1] + tr.s[1:])[bad]
            tr = self.trial(np.unique(np.concatenate([tr.s, mids])), per_interval, final)
            stale = 0 if tr.score < STALL_FACTOR * best else stale + 1
            best = min(best, tr.score)
            # (a method that re-times the knots has no error that must fall with bisection:
            # it is given one round fewer)
            if stale >= STALL_ROUNDS - (tr.mode != "time_law") and tr.score > 1.0:
                self.stalled = f"bisection stopped at {len(tr.s)} knots"
                break
        return tr

    def equidistribute(self, tr: Trial, order: float = 2.0,
                       target: float = STEP_TARGET) -> np.ndarray:
        """Knots re-placed from a trial's interval scores by the error model score ~ C h^p:
        interval i of width h_i and score e_i wants steps h_i (STEP_TARGET / e_i)^(1/p) (at
        most twice h_i and at least an eighth of it: the model is not trusted further); the
        knot density is integrated over each stretch between requested points and the fewest
        equal shares taken."""
        s, e = tr.s, np.maximum(tr.measure.interval_scores(self.tol), 1e-12)
        h = np.diff(s)
        want = h * np.clip((target / e) ** (1.0 / order), 0.125, 2.0)
        density = 1.0 / want  # intervals per unit path parameter, piecewise constant
        knots = [0.0]
        for a, b in zip(self.point_s[:-1], self.point_s[1:], strict=True):
            sel = (s[:-1] >= a - 1e-12) & (s[1:] <= b + 1e-12)
            if not np.any(sel):
                knots.append(float(b))
                continue
            cum = np.concatenate([[0.0], np.cumsum(h[sel] * density[sel])])
            n = max(1, int(np.ceil(cum[-1] - 1e-9)))
            edges = np.concatenate([[s[:-1][sel][0]], s[1:][sel]])
            knots.extend(np.interp(np.arange(1, n + 1) * cum[-1] / n, cum, edges)[:-1])
            knots.append(float(b))
        return np.unique(np.array(knots))

    def equidistributed(self, first: Trial, order: float = 4.0) -> Trial:
        """For a global interpolant (every knot shapes every interval: the C2 spline, whose
        path error shrinks like h^4) local windows only approximate: the knots are instead
        re-placed from each whole trial's interval scores (:meth:`equidistribute`) until the
        count stops falling, then bisected where an interval still misses."""
        tr, best = first, None
        lowest, stale = tr.score, 0
        safety = 1.0  # the model's target lowered by each miss: the re-placed set's errors
        # move with its neighbours, so the model alone approaches the tolerance slowly
        for _ in range(8):
            if not (self._budget_left()
                    and np.all(np.isfinite(tr.measure.interval_scores(self.tol)))):
                break
            if tr is not first:  # lowered by a miss, raised back by a success
                safety = float(np.clip(safety * np.sqrt(STEP_TARGET / tr.score), 0.25, 1.0))
            s = self.equidistribute(tr, order, STEP_TARGET * safety)
            if (best is not None and len(s) >= len(best.s)) or len(s) > MAX_KNOTS:
                break  # no fewer knots to be had, or too many
            tr = self.trial(s)
            if tr.score <= 1.0 and (best is None or len(tr.s) < len(best.s)):
                best = tr
            stale = 0 if tr.score < STALL_FACTOR * lowest else stale + 1
            lowest = min(lowest, tr.score)
            if best is None and stale >= STALL_ROUNDS:
                self.stalled = f"re-placing stopped helping at {len(tr.s)} knots"
                break
        return best if best is not None else self.refine(tr.s)

    # -------------------------------------------------------------- entry
    def run(self, placement: str, reuse: np.ndarray | None = None):
        """(Solution, CartesianDeviation, knots) of the method on the knots it needs."""
        chosen, label = None, placement
        if reuse is not None:
            chosen, label = self._from_followed(placement, reuse)
        if chosen is None:
            chosen = self._search(placement)
        if (placement == "adaptive" and chosen.score <= 1.0 and len(chosen.s) > 2
                and chosen.mode == "time_law" and self._budget_left()):
            # the step search is exact for local interpolants; for a global one (the C2
            # spline) or knots taken from another method it is not: no uniform count with
            # fewer knots may do better (a method that re-times the knots has no error that
            # falls with the count, so one uniform count below tells nothing)
            even = self.uniform(limit=len(chosen.s) - 1)
            if even is not None and better(even, chosen):
                chosen = even
        if chosen.score > 1.0 and self.best is not None and self.best.score < chosen.score:
            chosen = self.best
        # the reported figure: a denser, more refined check of the chosen knots
        final = self.trial(chosen.s, REPORT_SAMPLES, final=True)
        if final.score > 1.0 and chosen.score <= 1.0 and self._budget_left():
            final = self.refine(chosen.s, REPORT_SAMPLES, final=True)
        return (*self._result(final, label), final.s)

    def _from_followed(self, placement: str, reuse: np.ndarray) -> tuple[Trial | None, str]:
        """(trial, label) from the knots of the method whose path this one follows, or
        (None, placement) when they lead nowhere: uniform counts grow from that method's;
        adaptive knots are re-placed by the error model where its path bends off them."""
        followed = self.method.reuses_knots_of
        tr = self.trial(reuse)
        if placement == "uniform":  # equidistant knots stay equidistant
            chosen = tr if tr.score <= 1.0 else self.uniform(start=len(reuse) - 1)
            return chosen, f"{placement} (from the count of {followed})"
        if tr.score > 1.0 and tr.mode != "refused" and np.all(
                np.isfinite(tr.measure.interval_scores(self.tol))):
            method = METHODS.get(followed)
            order = 4.0 if method is not None and method.local_support is None else 2.0
            tr = self.refine(self.equidistribute(tr, order))
        if tr.score <= 1.0:
            return tr, f"{placement} (from the knots of {followed})"
        if tr.mode != "time_law" and self._budget_left():
            # it leaves the path: bisection did not get there, uniform counts may (from the
            # followed method's count, as the uniform placement searches them)
            even = self.uniform(start=len(reuse) - 1)
            return (even if even is not None and better(even, tr) else tr), placement
        return None, placement

    def _search(self, placement: str) -> Trial:
        first = self.trial(self.point_s)
        if first.mode != "time_law" and len(self.stop_s):
            # re-timing method on a path with corners: run it between the stops
            self.split_at_stops = True
            self.best = None
            first = self.trial(self.point_s)
        if first.score <= 1.0:
            return first
        if placement == "uniform":
            return self.uniform()
        if first.mode == "time_law":
            if self.method.local_support is None:
                chosen = self.equidistributed(first)
            else:
                # intervals that depend on their ends alone: whole trials check chains of
                # steps (the sweep); on neighbours too: their scores are not a function of
                # the step, so each step is searched on a local window
                chosen = (self.sweep(first) if self.method.local_support == 0
                          else self.trial(self.greedy()))
                if chosen.score > 1.0 and self.method.local_support > 0:
                    # the windows guessed the neighbours: where the whole set misses, re-place
                    # it from its own interval scores rather than halving intervals
                    chosen = self.equidistributed(chosen, order=3.0)
                else:
                    chosen = self.refine(chosen.s, checked=chosen)
            if chosen.score > 1.0 and self._budget_left():
                even = self.uniform()
                if even is not None and better(even, chosen):
                    chosen = even
            return chosen
        # the method re-times or leaves the path: local windows mean nothing; bisection
        # only halves, so it can need more knots than uniform: take the fewer
        bisected = self.refine(self.point_s)
        even = self.uniform() if self._budget_left() else None
        return even if even is not None and better(even, bisected) else bisected

    def _result(self, tr: Trial, placement: str) -> tuple[Solution, CartesianDeviation]:
        sol = tr.solution
        notes = []
        if self.refusals:
            notes.append("the method refused some knot sets (" + "; ".join(self.refusals[:3])
                         + ")")
        if tr.score > 1.0:
            notes.append("the tolerance was NOT met: best knots found are returned"
                         + (" (search budget exhausted)" if self.out_of_budget else "")
                         + (f" (the search stopped early: the error did not fall by "
                            f"{1 - STALL_FACTOR:.0%} in {STALL_ROUNDS} rounds of more knots; "
                            f"{self.stalled})" if self.stalled else "")
                         + (f" (knot cap {MAX_KNOTS})" if len(tr.s) >= MAX_KNOTS else ""))
        diags = list(sol.diagnostics)
        diags.append(Diagnostic("cartesian_knots", tr.s.tolist(), "",
                                f"{placement} knots, path parameters ({len(tr.s)} knots, "
                                f"{self.evaluations} method runs in the search)"))
        diags.append(_deviation_diagnostic(
            tr.measure, f"{DEFINITION[tr.mode]}; dense FK, {REPORT_SAMPLES} samples per "
            "knot interval, every local maximum refined"
            + ("; " + "; ".join(notes) if notes else "")))
        wt = None
        if sol.waypoint_times is not None and len(sol.waypoint_times) == len(tr.s):
            idx = np.searchsorted(tr.s, self.point_s)
            if np.allclose(tr.s[np.clip(idx, 0, len(tr.s) - 1)], self.point_s):
                wt = np.asarray(sol.waypoint_times, float)[idx]
        return Solution(sol.trajectory, diags, wt), deviation_of(self.ref, tr.measure,
                                                                 len(tr.s))


def _model_step(tried: list[tuple[float, float]], target: float,
                order: float) -> tuple[float, float]:
    """(next step, order) for one start from its (step, score) trials by score ~ C h^p.

    With a good and a bad step, the step is interpolated log-log between the longest good
    and the shortest bad one (their own exponent, kept inside the bracket); otherwise it is
    extrapolated from the last trial, the exponent estimated from the last two trials when
    they differ. The order returned (clipped to 1..4) is the model's for the next starts.
    """
    good = [(h, e) for h, e in tried if e <= 1.0]
    bad = [(h, e) for h, e in tried if e > 1.0 and np.isfinite(e)]
    if good and bad:
        hg, eg = max(good)
        hb, eb = min(bad)
        if hb > hg and eg > 0.0:
            p = float(np.log(eb / eg) / np.log(hb / hg))
            step = hg * (target / eg) ** (1.0 / float(np.clip(p, 0.5, 16.0)))
            gap = hb - hg
            return (float(np.clip(step, hg + 0.1 * gap, hb - 0.1 * gap)),
                    float(np.clip(p, 1.0, 4.0)))
    h, e = tried[-1]
    if len(tried) >= 2:
        h0, e0 = tried[-2]
        if e0 > 0.0 and e > 0.0 and np.isfinite(e0 * e) and abs(np.log(h / h0)) > 0.05 \
                and abs(np.log(e / e0)) > 0.05:
            order = float(np.clip(np.log(e / e0) / np.log(h / h0), 1.0, 4.0))
    if not np.isfinite(e):
        return 0.5 * h, order
    if e <= 0.0:
        return 4.0 * h, order
    return h * float(np.clip((target / e) ** (1.0 / order), 0.125, 4.0)), order


def _fitted_order(old: tuple[np.ndarray, np.ndarray], new: tuple[np.ndarray, np.ndarray],
                  order: float) -> float:
    """The exponent p of score ~ C h^p fitted between two trials: each new interval against
    the old one holding its middle (where their lengths differ by 10 % or more and both
    scores are positive), the median of log(e_new / e_old) / log(h_new / h_old), clipped to
    1..4; ``order`` when no pair qualifies."""
    (s0, e0), (s1, e1) = old, new
    j = np.clip(np.searchsorted(s0, 0.5 * (s1[:-1] + s1[1:])) - 1, 0, len(s0) - 2)
    h0, h1 = np.diff(s0)[j], np.diff(s1)
    ea, eb = e0[j], e1
    ok = (np.abs(np.log(h1 / h0)) > 0.1) & (ea > 0.0) & (eb > 0.0) & np.isfinite(ea * eb)
    if np.count_nonzero(ok) < 3:
        return order
    return float(np.clip(np.median(np.log(eb[ok] / ea[ok]) / np.log(h1[ok] / h0[ok])),
                         1.0, 4.0))


def _model_constants(s: np.ndarray, e: np.ndarray, order: float) -> np.ndarray:
    """C per interval of the error model score = C h^p (an interval scored 0 borrows the
    smallest positive constant, so its step stays finite)."""
    c = e / np.diff(s) ** order
    pos = c[c > 0.0]
    return np.where(c > 0.0, c, pos.min() if pos.size else 1e-12)
