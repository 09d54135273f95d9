"""Knot selection for one method on a Cartesian request (lecture §5, textbook §5).

:func:`solve` chooses the Cartesian knots **for that method** (the path deviation of
joint-linear interpolation shrinks like h^2, that of a C2 spline through the same IK knots like
h^4), runs the method on the IK solutions there, timed by the requested time law, and measures
the result with :mod:`solvers.cartesian.deviation`:

- ``uniform``: the smallest number of equidistant knots (per segment, in proportion to its
  share of the path) that meets the tolerance: counts predicted from the error model
  score ~ C n^-2 until one passes, then bisection, so the count below the answer fails
  (:mod:`solvers.cartesian.knot_counts`);
- ``adaptive``: from each knot the longest step that still meets the tolerance
  (:mod:`solvers.cartesian.knot_steps`: by whole trials for a method whose intervals depend on
  their end knots alone, on local windows of knots for one whose intervals depend on their
  neighbours), then a dense global re-check that bisects any interval still out of tolerance
  (Taylor's bounded deviation); for a global interpolant (``Method.local_support = None``: the
  C2 spline) the knots are re-placed from whole trials by the error model instead; uniform
  counts below the adaptive one are tried, so adaptive never needs more.

A method that follows another's path (``Method.reuses_knots_of``: the stop-at-every-knot
interpolants follow linear's joint path, TOPPRA re-times the spline, Ruckig passes TOPPRA's
knots) is first tried on that method's knots (those its search chose: the methods of a Plan
search side by side, their measures made together, and a follower waits for them); where it
misses, adaptive knots are re-placed from the measured interval scores by the error model
(:meth:`CountSearch.equidistribute`) and bisected, uniform counts grow from that method's;
where that still misses, the method's own search runs too and the better of the two is
kept (a path that leaves the other's between knots may need knots of its own). A
method that re-times the knots or leaves them has no meaningful local window: its knots come
from bisection and uniform counts, the fewer wins. The trials themselves (a method run on
knots and measured) are :mod:`solvers.cartesian.knot_trials`.

Search limits: at most :data:`~solvers.cartesian.knot_trials.MAX_KNOTS` knots and
:data:`~solvers.cartesian.knot_trials.MAX_SEARCH_SECONDS` per method (at most a quarter of the
remaining deadline); past them, or when more knots stop lowering the error, the best knots
found are returned with ``within_tolerance = False`` and a note. A step search in which not
even the shortest step meets the tolerance stops there and leaves the knots to the global
searches.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from solvers.cartesian import deviation as dev
from solvers.cartesian import knot_trials as trials
from solvers.cartesian import together
from solvers.cartesian.knot_counts import CountSearch
from solvers.cartesian.knot_steps import StepSearch
from solvers.cartesian.knot_trials import (
    DEFINITION,
    SEARCH_SAMPLES,
    STALL_FACTOR,
    STALL_ROUNDS,
    Trial,
    better,
    knots_for,
)
from solvers.cartesian.reference import REPORT_SAMPLES, CartesianReference
from solvers.method import Method
from solvers.methods import METHODS
from solvers.problem import Diagnostic, Problem, Reason, Solution, SolverError
from solvers.result import CartesianDeviation

#: a follower scoring no less than this fraction below the followed method on its knots is no
#: closer to the path than it (its uniform counts below them need no second search)
SAME_PATH = 1e-2
#: integration steps of a path-following method: from 16 up to this
MAX_STEPS = 4096
#: the score the step-count model aims at
STEP_AIM = 0.8


def solve(method: Method, problem: Problem) -> tuple[Solution, CartesianDeviation]:
    """Choose knots for ``method`` on the Cartesian request of ``problem``, run it, measure."""
    return together.measured_now(problem.cartesian.checker, solve_steps(method, problem))


def solve_steps(method: Method, problem: Problem):
    """:func:`solve` as a generator: it yields every measure the search asks for, a (job,
    settings), and is sent (Measure, seconds), so that the requests of all methods of a
    Plan can be measured together (:func:`solvers.cartesian.together.run_together`); it
    yields None while it waits for the knots of the method it follows; returns (Solution,
    CartesianDeviation)."""
    ref: CartesianReference = problem.cartesian
    if not ref.planned:
        raise SolverError(Reason.NOT_APPLICABLE, "orientation interpolation matrix_diagnostic "
                          "is a diagnostic only (its matrices are not rotations): no "
                          "motion is planned; see matrix_interpolation_orthonormality_error",
                          not_applicable=True)
    ref.searching.add(method.name)
    try:
        followed = method.reuses_knots_of
        while followed in ref.searching and followed not in ref.chosen:
            yield None  # (nothing to measure) the knots of the method it follows come first
        if method.cartesian_knots == "integrate":
            return (yield from _integrate(method, problem, ref))
        search = _KnotSearch(ref, method, problem)
        solution, deviation, knots, score = yield from search.run(
            ref.request.knot_placement, ref.chosen.get(followed))
        ref.chosen[method.name] = (knots, score)
        return solution, deviation
    finally:
        ref.searching.discard(method.name)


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
    """Run a path-following method; with ``steps = 0`` (auto) grow the step count from 16 by
    the error model score ~ C n^-p (p = 2 until two counts measure it; at least 1.25-fold, at
    most 4-fold) until the reported (denser, refined) deviation meets the tolerance (at most
    :data:`MAX_STEPS`), keeping the best; damping-limited errors (near singularities) stop
    the growth early."""
    s_pts = ref.path.boundaries
    knots = knots_for(ref, s_pts, ref.point_t)
    auto = float(problem.options.get("steps", 0)) == 0
    steps = 16 if auto else int(problem.options["steps"])
    tol = ref.tolerance

    def measured(sol, final):  # asked for (measured together with the other methods')
        t = sol.trajectory.breaks
        if final:
            m, _ = yield (dev.Job(sol.trajectory, t, ref.timelaw.s(t),
                                  per_interval=SEARCH_SAMPLES),
                          dev.Settings(dev.REPORT_REFINE_ROUNDS, timing=True,
                                       speed=True, bound=True))
            return m
        m, _ = yield (dev.Job(sol.trajectory, t, ref.timelaw.s(t),
                              per_interval=SEARCH_SAMPLES // 2),
                      dev.Settings(timing=tol.timing > 0.0))
        return m

    # best: (solution, measure, score, whether the measure is the reported figure)
    best, stale, last, order = None, 0, None, 2.0
    while True:
        problem.deadline.check()
        opts = {**dict(problem.options), "steps": steps}
        sol = method.solve(replace(problem, knots=knots, options=opts))
        # the first count (16 steps) usually meets the tolerance: the reported figure
        # decides it at once; later counts are screened by the cheaper search figure first
        final = best is None
        m = yield from measured(sol, final)
        score = m.score(tol)
        if score <= 1.0 and not final:  # the reported figure decides
            m, final = (yield from measured(sol, True)), True
            score = m.score(tol)
        if best is None or score < best[2]:
            stale = 0 if best is None or score < STALL_FACTOR * best[2] else stale + 1
            best = (sol, m, score, final)
        else:
            stale += 1
        if not auto or best[2] <= 1.0 or steps >= MAX_STEPS or stale >= STALL_ROUNDS:
            break  # (stale: no longer improving, damping - not the step - limits it)
        if last is not None and 0.0 < score < last[1] < np.inf:
            order = float(np.clip(np.log(last[1] / score) / np.log(steps / last[0]), 1.0, 4.0))
        last = (steps, score)
        # aimed below the tolerance (the first exponent is a guess); an error that grew with
        # the count (damping at work) is doubled past
        grow = ((score / STEP_AIM) ** (1.0 / order)
                if np.isfinite(score) and score <= best[2] else 2.0)
        steps = int(min(MAX_STEPS, np.ceil(steps * min(max(grow, 1.25), 4.0))))
    sol, m = best[0], best[1]
    if not best[3]:  # the best stayed out of tolerance: its figure, as reported
        m = yield from measured(sol, True)
    sol.diagnostics.append(_deviation_diagnostic(
        m, f"dense FK of the integrated trajectory, {SEARCH_SAMPLES} samples per integration "
        "step" + (" (step count chosen for the tolerance)" if auto else "")))
    return sol, deviation_of(ref, m, len(sol.trajectory.breaks))


class _KnotSearch(StepSearch, CountSearch):
    """Knot selection for one method (uniform or adaptive), with dense re-checks: the
    strategies of :mod:`~solvers.cartesian.knot_steps` and :mod:`~solvers.cartesian.knot_counts`
    put together."""

    # -------------------------------------------------------------- entry
    def run(self, placement: str, reuse: tuple[np.ndarray, float] | None = None):
        """(Solution, CartesianDeviation, knots, their search score) of the method on the
        knots it needs; ``reuse``: (knots, search score) of the method it follows. A
        generator that asks for its measures (see :func:`solve_steps`)."""
        chosen, label, searched_below = None, placement, False
        if reuse is not None:
            first = yield from self.trial_steps(reuse[0])
            chosen, label = yield from self._from_followed(placement, first)
            # as many knots as the followed method, scoring at least as much as it on its
            # knots: the same geometric path (TOPPRA on the spline's curve, the cycloid on
            # linear's chords) or one further off it (the trapezoid's bent chords); the
            # uniform counts below, which that method has searched, do not pass here either
            searched_below = (chosen is not None and len(chosen.s) == len(reuse[0])
                              and first.mode != "refused"
                              and first.score >= (1.0 - SAME_PATH) * reuse[1])
        if chosen is None:
            chosen = yield from self._search(placement)
        elif chosen.score > 1.0 and self._budget_left():
            # the followed method's knots led nowhere within the tolerance: the method's own
            # search may (its path leaves the other's between knots), the better one is kept
            own = yield from self._search(placement)
            if better(own, chosen):
                chosen, label, searched_below = own, placement, False
        if (placement == "adaptive" and chosen.score <= 1.0 and len(chosen.s) > 2
                and not searched_below and self._budget_left()
                and not self.uniform_out_of_reach(chosen)):
            # the step search is exact for local interpolants; for a global one (the C2
            # spline) or knots taken from another method it is not: no uniform count with
            # fewer knots may do better (for a method that re-times the knots, whose error
            # need not fall with the count, counts down to half are searched)
            even = yield from self.uniform(limit=len(chosen.s) - 1)
            if even is not None and better(even, chosen):
                chosen = even
        if chosen.score > 1.0 and self.best is not None and self.best.score < chosen.score:
            chosen = self.best
        # the methods that follow this one start from the chosen knots now, while the
        # reported figures wait to be measured together (a re-placement below comes after)
        self.ref.chosen[self.method.name] = (chosen.s, chosen.score)
        # the reported figure: a denser, more refined check of the chosen knots
        final = yield from self.trial_steps(chosen.s, REPORT_SAMPLES, final=True)
        if final.score > 1.0 and chosen.score <= 1.0 and self._budget_left():
            final = yield from self.refine(chosen.s, REPORT_SAMPLES, final=True)
        searched = chosen.score if np.array_equal(final.s, chosen.s) else final.score
        return (*self._result(final, label), final.s, searched)

    def _from_followed(self, placement: str, first: Trial) -> tuple[Trial | None, str]:
        """(trial, label) from ``first``, the trial on the knots of the method whose path this
        one follows, or (None, placement) when they lead nowhere: uniform counts grow from
        that method's; adaptive knots are re-placed by the error model where its path bends
        off them."""
        followed = self.method.reuses_knots_of
        tr, reuse = first, first.s
        if placement == "uniform":  # equidistant knots stay equidistant
            chosen = tr if tr.score <= 1.0 else (yield from self.uniform(start=len(reuse) - 1))
            return chosen, f"{placement} (from the count of {followed})"
        if tr.score > 1.0 and tr.mode != "refused" and np.all(
                np.isfinite(tr.measure.interval_scores(self.tol))):
            method = METHODS.get(followed)
            order = 4.0 if method is not None and method.local_support is None else 2.0
            tr = yield from self.refine(self.equidistribute(tr, order), beat=tr.score)
        if tr.score <= 1.0:
            return tr, f"{placement} (from the knots of {followed})"
        if tr.mode != "time_law" and self._budget_left():
            # it leaves the path: bisection did not get there, uniform counts may (from the
            # followed method's count, as the uniform placement searches them)
            even = yield from self.uniform(start=len(reuse) - 1)
            return (even if even is not None and better(even, tr) else tr), placement
        return None, placement

    def _search(self, placement: str) -> Trial:
        first = yield from self.trial_steps(self.point_s)
        if first.mode != "time_law" and len(self.stop_s):
            # re-timing method on a path with corners: run it between the stops
            self.split_at_stops = True
            self.best = None
            first = yield from self.trial_steps(self.point_s)
        if first.score <= 1.0:
            return first
        if placement == "uniform":
            return (yield from self.uniform())
        if first.mode == "time_law":
            if self.method.local_support is None:
                chosen = yield from self.equidistributed(first)
            else:
                # intervals that depend on their ends alone: whole trials check chains of
                # steps (the sweep); on neighbours too: their scores are not a function of
                # the step, so each step is searched on a local window
                if self.method.local_support == 0:
                    chosen = yield from self.sweep(first)
                else:
                    chosen = yield from self.trial_steps((yield from self.greedy()))
                if chosen.score > 1.0 and self.method.local_support > 0:
                    # the windows guessed the neighbours: where the whole set misses, re-place
                    # it from its own interval scores rather than halving intervals
                    chosen = yield from self.equidistributed(chosen, order=3.0)
                else:
                    chosen = yield from self.refine(chosen.s, checked=chosen)
            if chosen.score > 1.0 and self._budget_left():
                even = yield from self.uniform()
                if even is not None and better(even, chosen):
                    chosen = even
            return chosen
        # the method re-times or leaves the path: local windows mean nothing; bisection
        # only halves, so it can need more knots than uniform: take the fewer
        bisected = yield from self.refine(self.point_s)
        even = (yield from self.uniform()) if self._budget_left() else None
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
                         + (f" (knot cap {trials.MAX_KNOTS})"
                            if len(tr.s) >= trials.MAX_KNOTS else ""))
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
