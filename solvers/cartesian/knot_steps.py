"""Adaptive knot steps (lecture §5): from each knot the longest step that meets the tolerance.

For a per-interval bound this greedy choice needs the fewest knots. Two ways to find the steps:

- :meth:`StepSearch.sweep`, for a method whose intervals depend on their two end knots alone
  (``Method.local_support = 0``: joint-linear, the task-velocity cubic): whole trials, every
  interval measured at once, so one run of the method checks a chain of predicted steps;
- :meth:`StepSearch.greedy`, for a method whose intervals depend on their neighbours as well
  (``Method.local_support = 1``: the heuristic cubic): one step at a time, each checked with
  the method run on a local window of knots (:meth:`~KnotTrials._local_score`).

Both drive the step length by the error model score ~ C h^p (p fitted between trials or from
each good/bad bracket).
"""

from __future__ import annotations

import numpy as np

from solvers.cartesian import knot_trials as trials
from solvers.cartesian.knot_trials import STALL_FACTOR, STALL_ROUNDS, STEP_TARGET, KnotTrials, Trial

#: lower edge of the accepted band of a step checked on a local window (:meth:`greedy`)
WINDOW_BAND = 0.9
#: relative resolution of the step length (stop when good and bad steps are this close), most
#: trials after the first success
STEP_RESOLUTION = 0.02
STEP_TRIALS = 8
#: whole trials of the sweep at most, and trials after which a step that still misses the
#: band is searched alone
MAX_SWEEPS = 64
SWEEP_RETRIES = 3


class StepSearch(KnotTrials):
    """The greedy step searches on a method's trials."""

    def _longest_step(self, prev: float | None, cur: float, h: float, rest: float,
                      order: float, min_step: float, band: float = STEP_TARGET
                      ) -> tuple[float, float | None, float, float]:
        """Longest step from ``cur`` meeting the tolerance: (good, bad or None, order, the
        score of good; inf when no step met it).

        Every accepted step was checked (score <= 1). The trial lengths come from the error
        model score(h) ~ C h^p (p = ``order``, re-estimated from each bracket): extrapolated
        from one checked step, interpolated in log-log between a good and a bad one
        (bisected when that lands on the bad side twice running), aimed at the middle of
        the band ``[band, 1]``; the search stops at a score in the band,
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
        e = yield from self._local_score(prev, cur, cur + h)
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
                e = yield from self._local_score(prev, cur, cur + trial)
                if e <= 1.0:
                    good, e_good = trial, e
                else:
                    bad, e_bad = trial, e
        bad_streak = 0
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
            elif bad_streak >= 2:  # the secant keeps landing on the bad side (the error
                # jumps inside the bracket, as where the sign rule switches): bisect
                trial = 0.5 * (good + bad)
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
            e = yield from self._local_score(prev, cur, cur + trial)
            if e <= 1.0:
                good, e_good, bad_streak = trial, e, 0
            else:
                bad, e_bad, bad_streak = trial, e, bad_streak + 1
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
        min_step = 1.0 / trials.MAX_KNOTS
        order = 2.0
        aim = 0.5 * (WINDOW_BAND + 1.0)
        h_full = None
        for a_seg, b_seg in zip(b[:-1], b[1:], strict=True):
            cur = a_seg
            last = None  # (step, score) of the previous full step in this segment
            while b_seg - cur > 1e-12:
                if not self._budget_left() or len(knots) >= trials.MAX_KNOTS:
                    return np.unique(np.concatenate([knots, self.point_s[self.point_s > cur]]))
                rest = b_seg - cur
                good, bad, order, e_good = yield from self._longest_step(
                    prev, cur, h, rest, order, min_step, WINDOW_BAND)
                if good <= min_step and e_good == np.inf:
                    # not even the shortest step meets the tolerance here: stepping on at it
                    # would only run the method once per shortest step up to the knot cap;
                    # the global searches that follow take over from the requested points
                    self.stalled = (f"no step of the path from s = {cur:.6g} met the "
                                    "tolerance, down to the shortest")
                    return np.unique(np.concatenate([knots, self.point_s[self.point_s > cur]]))
                if good < rest and rest - good < 0.05 * good:  # a sliver would be left
                    # before the point: reach the point in one step if that checks, else
                    # keep the sliver (a step no longer than the rest already failed: do
                    # not try it)
                    if (bad is None or bad > rest) and (yield from self._local_score(
                            prev, cur, b_seg)) <= 1.0:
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
        min_step = 1.0 / trials.MAX_KNOTS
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
            if len(s) >= trials.MAX_KNOTS or not self._budget_left():
                break
            cur = float(s[i])
            rest = float(points[points > cur + 1e-12][0]) - cur
            tried = history[cur]
            if len(tried) >= SWEEP_RETRIES and cur not in fixed:
                prev = float(s[i - 1]) if i > 0 else None
                good, _, order, _ = yield from self._longest_step(
                    prev, cur, tried[-1][0], rest, order, min_step)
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
            knots = np.unique(np.array(knots))
            if np.all(e <= 1.0) and len(knots) > len(s):
                return tr  # it meets the tolerance and the model asks for more knots
            tr = yield from self.trial_steps(knots)
        return tr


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
