"""Knot counts and re-placement on whole trials (lecture §5).

:meth:`CountSearch.uniform`: the smallest number of equidistant knots that meets the tolerance
(the count below it fails); :meth:`CountSearch.refine`: bisection of every interval still out
of tolerance (Taylor's bounded deviation); :meth:`CountSearch.equidistributed`: knots re-placed
from a whole trial's interval scores by the error model score ~ C h^p, for a method where every
knot shapes every interval (the C2 spline) or whose local windows only guess.
"""

from __future__ import annotations

import numpy as np

from solvers.cartesian import knot_trials as trials
from solvers.cartesian.knot_trials import (
    SEARCH_SAMPLES,
    STALL_FACTOR,
    STALL_ROUNDS,
    STEP_TARGET,
    KnotTrials,
    Trial,
)


class CountSearch(KnotTrials):
    """Knot-count searches and re-placements on a method's trials."""

    def uniform_knots(self, m: int) -> np.ndarray:
        """About m equidistant intervals over the path, every requested point a knot."""
        b = self.point_s
        parts = []
        for a, c in zip(b[:-1], b[1:], strict=True):
            n = max(1, int(np.ceil(m * (c - a) - 1e-9)))
            parts.append(np.linspace(a, c, n + 1)[:-1])
        return np.concatenate(parts + [[1.0]])

    def largest_below(self, limit: int) -> int | None:
        """The largest interval count m whose uniform knots number at most ``limit`` (None
        when even one interval per segment needs more)."""
        m = max(1, limit - 1)
        while m > 1 and len(self.uniform_knots(m)) > limit:
            m -= 1
        return m if len(self.uniform_knots(m)) <= limit else None

    def uniform_out_of_reach(self, tr: Trial) -> bool:
        """For a passing trial that keeps the time law: its interval scores say no uniform
        count with fewer knots can pass. The largest uniform count below it spaces its knots
        H apart in each segment; an interval of width h scoring e there would score at
        least e H / h at width H (the error grows at least linearly with the interval: a
        first-order error is the slowest here), and a score over
        :data:`OUT_OF_REACH` at that count is taken as out of reach."""
        if tr.mode != "time_law" or not np.all(np.isfinite(tr.measure.interval_scores(self.tol))):
            return False
        m = self.largest_below(len(tr.s) - 1)
        if m is None:
            return True
        even = self.uniform_knots(m)
        h = np.diff(tr.s)
        seg = np.clip(np.searchsorted(even, 0.5 * (tr.s[:-1] + tr.s[1:])) - 1, 0, len(even) - 2)
        wide = np.diff(even)[seg]
        e = tr.measure.interval_scores(self.tol)
        return bool(np.max(e * np.maximum(wide / h, 1.0)) > OUT_OF_REACH)

    def uniform(self, limit: int | None = None, start: int = 1) -> Trial | None:
        """Smallest uniform count meeting the tolerance, searched up to ``limit`` knots.

        Counts grow by the error model score ~ C m^-2 (at least by one, at most 4-fold)
        until one passes, then the count where the model through the last failing and the
        passing count reaches the tolerance (twice at most), then bisection between them
        (from ``start`` intervals: a count known to fail, e.g. that of the method whose path
        this one follows). None when ``limit < MAX_KNOTS`` (the default) and no count up to it
        passes.
        """
        limit = trials.MAX_KNOTS if limit is None else limit
        m, lo, hi, hi_trial = max(1, start), 0, None, None
        last, order = None, 2.0  # the previous (count, score); the model's exponent
        best, stale, halvings = np.inf, 0, 0
        if limit < trials.MAX_KNOTS:  # below a count already met: the largest count under it first
            m = self.largest_below(limit)
            if m is None:
                return None
            tr = yield from self.trial_steps(self.uniform_knots(m))
            if tr.score <= 1.0:
                hi, hi_trial = m, tr
                lo = max(0, int(m * 0.7))  # (below it the count is bisected down to a failure)
                while lo > 0 and self._budget_left():
                    tr = yield from self.trial_steps(self.uniform_knots(lo))
                    if tr.score > 1.0:
                        break
                    hi, hi_trial, lo = lo, tr, int(lo * 0.7)
            elif tr.mode == "time_law" or tr.score > DOWN_SCORE:
                # the error falls with the count: no fewer knots pass; or, for a method
                # that re-times the knots, the count just below misses by too much for
                # fewer to pass
                return None
            else:  # a method that re-times the knots, near the tolerance just below: its
                # error need not fall with the count, so counts down to half are searched
                m = max(1, m // 2)
        while hi is None and self._budget_left():
            s = self.uniform_knots(m)
            if len(s) > limit:
                if limit < trials.MAX_KNOTS:
                    return None
                break
            tr = yield from self.trial_steps(s)
            if tr.score <= 1.0:
                hi, hi_trial = m, tr
                break
            lo = m
            if tr.mode == "refused" or len(s) >= trials.MAX_KNOTS:  # more knots will not help
                break
            if (tr.mode != "time_law" and tr.score > DIVERGE * best and last is not None
                    and m - last[0] > 2 and halvings < 2):
                # a method that re-times dense knots left the path far more here: the counts
                # between the last one and this may still hold the time law
                halvings += 1
                m = (last[0] + m) // 2
                continue
            stale = 0 if tr.score < STALL_FACTOR * best else stale + 1
            if _stalled(tr, best, stale):
                self.stalled = f"more uniform knots stopped helping at {len(s)}"
                break
            best = min(best, tr.score)
            # score ~ C m^-p: p = 2 (joint-linear) until two counts measure it (a first-order
            # error, as the coordinated trapezoid's, needs twice the growth)
            if last is not None and 0.0 < tr.score < last[1] < np.inf:
                order = float(np.clip(np.log(last[1] / tr.score) / np.log(m / last[0]),
                                      0.5, 4.0))
            last = (m, tr.score)
            grow = (tr.score / STEP_TARGET) ** (1.0 / order) if np.isfinite(tr.score) else 2.0
            # the model is trusted up to 4-fold, and only 2-fold for a method that left the
            # requested timing (its error need not follow the knot spacing)
            m = int(min(max(m + 1, np.ceil(m * min(grow, 4.0 if tr.mode == "time_law"
                                                   else 2.0))), trials.MAX_KNOTS))
        if hi is None:
            return None if limit < trials.MAX_KNOTS else self.best
        model_steps = 0
        while hi - lo > 1 and self._budget_left():
            mid = (lo + hi) // 2
            lo_tr = self._trials.get(self._key(self.uniform_knots(lo))) if lo > 0 else None
            if model_steps < 2 and lo_tr is not None and lo_tr.mode == hi_trial.mode:
                # the count where the error model through the bracket's ends reaches the
                # tolerance (score ~ C m^-p, p from the two), inside the bracket
                e_lo, e_hi = lo_tr.score, hi_trial.score
                if np.isfinite(e_lo) and 0.0 < e_hi < 1.0 < e_lo:
                    p = np.log(e_lo / e_hi) / np.log(hi / lo)
                    mid = int(np.clip(np.ceil(lo * e_lo ** (1.0 / p) - 1e-9), lo + 1, hi - 1))
                model_steps += 1
            tr = yield from self.trial_steps(self.uniform_knots(mid))
            if tr.score <= 1.0:
                hi, hi_trial = mid, tr
            else:
                lo = mid
        return hi_trial

    def refine(self, s: np.ndarray, per_interval: int = SEARCH_SAMPLES,
               final: bool = False, checked: Trial | None = None,
               beat: float = np.inf) -> Trial:
        """Dense global re-check; bisect every interval still out of tolerance (Taylor).
        ``checked``: the trial of ``s`` when it was already run; ``beat``: the best score
        of knots tried before (the stall and divergence rules count from it)."""
        tr = checked if checked is not None else (
            yield from self.trial_steps(s, per_interval, final))
        best, stale = min(beat, tr.score), 0
        if tr.score > 1.0 and _stalled(tr, best, 0):
            return tr
        while (tr.score > 1.0 and tr.mode != "refused" and len(tr.s) < trials.MAX_KNOTS
               and self._budget_left()):
            bad = tr.measure.interval_scores(self.tol) > 1.0
            if not np.any(bad):
                break
            mids = 0.5 * (tr.s[:-1] + tr.s[1:])[bad]
            tr = yield from self.trial_steps(np.unique(np.concatenate([tr.s, mids])),
                                             per_interval, final)
            stale = 0 if tr.score < STALL_FACTOR * best else stale + 1
            if tr.score > 1.0 and _stalled(tr, best, stale):
                self.stalled = f"bisection stopped at {len(tr.s)} knots"
                break
            best = min(best, tr.score)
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
            if tr.score > 1.0 and tr is not first:
                # a failing re-placement is re-placed with more knots, not as many moved about
                for _ in range(16):
                    if len(s) > len(tr.s):
                        break
                    safety *= 0.9
                    s = self.equidistribute(tr, order, STEP_TARGET * safety)
            if (best is not None and len(s) >= len(best.s)) or len(s) > trials.MAX_KNOTS:
                break  # no fewer knots to be had, or too many
            tr = yield from self.trial_steps(s)
            if tr.score <= 1.0 and (best is None or len(tr.s) < len(best.s)):
                best = tr
            stale = 0 if tr.score < STALL_FACTOR * lowest else stale + 1
            lowest = min(lowest, tr.score)
            if best is None and stale >= STALL_ROUNDS:
                self.stalled = f"re-placing stopped helping at {len(tr.s)} knots"
                break
        return best if best is not None else (yield from self.refine(tr.s))


#: the score a linear error model must predict at the largest uniform count below a passing
#: trial for that count to be taken as out of reach, untried (:meth:`uniform_out_of_reach`)
OUT_OF_REACH = 2.0

#: a method that re-times the knots searches uniform counts below an adaptive result down to
#: half of it only when the count just below scores at most this (a miss by more leaves no
#: count under it in reach: each measured case's score grows well past it further down)
DOWN_SCORE = 2.0

#: a method that re-times the knots stops adding knots when a trial's score is this many
#: times the best so far (more knots made it leave the path further)
DIVERGE = 4.0


def _stalled(tr: Trial, best: float, stale: int) -> bool:
    """More knots stopped helping: the score has not fallen by STALL_FACTOR in STALL_ROUNDS
    rounds; for a method that re-times the knots (its error need not fall with the count) one
    round fewer, or at once when the score rose to DIVERGE times the best."""
    if tr.mode == "time_law":
        return stale >= STALL_ROUNDS
    return stale >= STALL_ROUNDS - 1 or tr.score > DIVERGE * best
