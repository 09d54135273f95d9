"""One method run on Cartesian knots and measured: the trials of the knot search.

:class:`KnotTrials` runs a method on the IK solutions at given path parameters, timed by the
requested time law (:meth:`KnotTrials.trial_steps`: the whole path; :meth:`KnotTrials._local_score`:
one interval on a local window of knots, the step search's check), and measures the result with
:mod:`solvers.cartesian.deviation`. A method that re-times its knots (TOPPRA, Ruckig) is run on
each corner-free stretch separately and measured against the path with its own times. It
keeps the best trial, the refusals and the search's time budget; the placement strategies
built on it are in :mod:`solvers.cartesian.knot_steps` and
:mod:`solvers.cartesian.knot_counts`, put together by :mod:`solvers.cartesian.knot_search`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from solvers.cartesian import deviation as dev
from solvers.cartesian.reference import CartesianKnots, CartesianReference
from solvers.method import Method
from solvers.problem import Diagnostic, Problem, Reason, Solution, SolverError
from solvers.trajectory import Trajectory

#: wall-clock budget of one method's knot search, s (the deadline is polled as well)
MAX_SEARCH_SECONDS = 10.0
#: dense samples per knot interval during the search (the reported figure: REPORT_SAMPLES)
SEARCH_SAMPLES = 16
#: method runs and trials remembered per method (the most recent)
MEMO = 16
#: most knots any method gets (the search stops there and reports the best it found)
MAX_KNOTS = 2000
#: the score the error model aims a step or a re-placement at
STEP_TARGET = 0.97
#: a knot-count search stops early when its score has not fallen below STALL_FACTOR x its
#: best for STALL_ROUNDS rounds in a row
STALL_FACTOR = 0.9
STALL_ROUNDS = 3


def knots_for(ref: CartesianReference, s: np.ndarray, t_abs: np.ndarray) -> CartesianKnots:
    """The knots a method is given: path parameters s, times from ``t_abs[0]``."""
    return CartesianKnots(ref, s, t_abs - t_abs[0], float(t_abs[0]))


@dataclass
class Trial:
    s: np.ndarray
    solution: Solution
    measure: dev.Measure
    score: float
    mode: str  # "time_law" | "retimed" | "nearest" | "refused"


def better(a: Trial, b: Trial) -> bool:
    """a is better than b: within tolerance with fewer knots, else a smaller error."""
    if a.score <= 1.0 and b.score <= 1.0:
        return len(a.s) < len(b.s)
    if a.score <= 1.0 or b.score <= 1.0:
        return a.score <= 1.0
    return a.score < b.score


DEFINITION = {
    "time_law": "the method keeps the requested time law",
    "retimed": "the method re-timed the knots (same geometry, its own times)",
    "nearest": "the method leaves the knot timing",
    "refused": "the method refused these knots",
}


class KnotTrials:
    """Trials of one method on Cartesian knots, with the best kept and the budget watched."""

    def __init__(self, ref: CartesianReference, method: Method, problem: Problem) -> None:
        self.ref, self.method, self.problem = ref, method, problem
        self.tol = ref.tolerance
        self.started = time.perf_counter()
        # leave time for the other methods of the plan: at most a quarter of what is left
        remaining = problem.deadline.remaining()
        self.budget = MAX_SEARCH_SECONDS if remaining is None else max(
            0.0, min(MAX_SEARCH_SECONDS, 0.25 * remaining))
        self.evaluations = 0
        self.best: Trial | None = None
        self.out_of_budget = False
        self.point_s = ref.path.boundaries
        self.split_at_stops = False
        self.refusals: list[str] = []
        self.refuses_velocities = False
        self.stalled: str | None = None  # why a search stopped early (error not improving)
        self.stop_s = ref.path.boundaries[ref.path.corners()]
        # runs and trials already made (a search may come back to a knot set: the final
        # check of the chosen knots, a count the uniform search tried before)
        self._runs: dict[tuple, tuple[Solution, np.ndarray]] = {}
        self._trials: dict[tuple, Trial] = {}

    # -------------------------------------------------------------- one trial
    def _budget_left(self) -> bool:
        self.problem.deadline.check()
        if time.perf_counter() - self.started > self.budget:
            self.out_of_budget = True
        return not self.out_of_budget

    def _run(self, s: np.ndarray, exact_velocities: bool = False, memo: bool = True):
        """Run the method on knots s; returns (solution, absolute knot times).

        ``exact_velocities``: give the requested joint velocities J^+ x_dot at every knot as
        ``problem.velocities`` (local windows: their ends are not at rest). ``memo``: remember
        the run (whole trials; not the local windows, which are many and never repeat).
        """
        key = (np.asarray(s, float).tobytes(), exact_velocities, self.split_at_stops)
        done = self._runs.get(key)
        if done is not None:
            return done
        ref = self.ref
        q = ref.ik(s)
        t_abs = ref.knot_times(s)  # the requested points keep their exact (given) times
        vel = ref.knot_velocities(q, s, t_abs) if exact_velocities else None
        self.evaluations += 1
        if self.split_at_stops:
            sol = self._run_split(s, q, t_abs)
        else:
            sub = replace(self.problem, positions=q, times=t_abs - t_abs[0], velocities=vel,
                          knots=knots_for(ref, s, t_abs))
            sol = self.method.solve(sub)
        if memo:
            if len(self._runs) >= MEMO:
                self._runs.pop(next(iter(self._runs)))
            self._runs[key] = (sol, t_abs)
        return sol, t_abs

    def _run_split(self, s: np.ndarray, q: np.ndarray, t_abs: np.ndarray) -> Solution:
        """The method run separately on each stretch between stops, chained in time.

        The requested tool is at rest at every corner, so a method that re-times its own
        spline (which would round the corner) is run on each corner-free stretch instead.
        """
        cuts = [0] + [int(np.searchsorted(s, b)) for b in self.stop_s] + [len(s) - 1]
        parts, times, diags = [], [0.0], []
        offset = 0.0
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if b <= a:
                continue
            sl = slice(a, b + 1)
            sub = replace(self.problem, positions=q[sl], times=t_abs[sl] - t_abs[a],
                          velocities=None, knots=knots_for(self.ref, s[sl], t_abs[sl]))
            sol = self.method.solve(sub)
            parts.append(sol.trajectory)
            wt = sol.waypoint_times if sol.waypoint_times is not None else np.linspace(
                0.0, sol.trajectory.duration, b - a + 1)
            times.extend(offset + np.asarray(wt[1:], float))
            offset += sol.trajectory.duration
            diags.extend(sol.diagnostics)
        diags.append(Diagnostic("cartesian_stretches", list(self.stop_s), "",
                                "the method was run separately between the stops at these "
                                "path parameters (corners, where the tool is at rest)"))
        return Solution(Trajectory.concatenate(parts), diags, np.array(times))

    def _timing(self, sol: Solution, t_rel: np.ndarray) -> tuple[str, np.ndarray]:
        """(mode, the knots' times on the trajectory) of ``sol`` run on knots timed t_rel."""
        traj, wt = sol.trajectory, sol.waypoint_times
        same_times = wt is not None and len(wt) == len(t_rel) and np.allclose(
            wt, t_rel, atol=1e-9)
        same_span = abs(traj.duration - t_rel[-1]) <= 1e-6 * max(1.0, t_rel[-1])
        if same_times or (wt is None and same_span):
            return "time_law", t_rel
        if wt is not None and len(wt) == len(t_rel) and np.all(np.diff(wt) > 0):
            return "retimed", np.asarray(wt, float)
        return "nearest", np.linspace(0.0, traj.duration, len(t_rel))

    def _request(self, sol: Solution, s: np.ndarray, t_abs: np.ndarray, per_interval: int,
                 rounds: int = dev.REFINE_ROUNDS, intervals=None, speed: bool = False):
        """(mode, (job, settings)): how the measure of ``sol`` run on knots s is made."""
        mode, knot_t = self._timing(sol, t_abs - t_abs[0])
        job = dev.Job(sol.trajectory, knot_t, s, float(t_abs[0]), mode == "time_law",
                      intervals, per_interval)
        settings = dev.Settings(rounds, speed or self.tol.timing > 0.0, speed,
                                None if speed else self.tol, speed)
        return mode, (job, settings)

    def _key(self, s: np.ndarray, per_interval: int = SEARCH_SAMPLES, final: bool = False):
        """The memo key of a trial on knots s."""
        return (np.asarray(s, float).tobytes(), per_interval, final, self.split_at_stops)

    def _asked(self, request):
        """Ask for a measure: yield ``request`` (job, settings), be sent (Measure, seconds)
        when it is made, and return that. The methods of a Plan ask side by side and their
        requests are measured together (:func:`solvers.cartesian.together.run_together`):
        the time spent waiting for the other methods is not this search's budget."""
        asked = time.perf_counter()
        reply = yield request
        self.started += max(0.0, time.perf_counter() - asked - reply[1])
        return reply

    def trial_steps(self, s: np.ndarray, per_interval: int = SEARCH_SAMPLES,
                    final: bool = False):
        """The trial of the method on knots s (remembered), a generator that asks for its
        measure (:meth:`_asked`); returns the Trial."""
        key = self._key(s, per_interval, final)
        done = self._trials.get(key)
        if done is None:
            done = yield from self._trial(s, per_interval, final)
            if done.mode != "refused":
                if len(self._trials) >= MEMO:
                    self._trials.pop(next(iter(self._trials)))
                self._trials[key] = done
        return done

    def _trial(self, s: np.ndarray, per_interval: int, final: bool):
        try:
            sol, t_abs = self._run(s)
        except SolverError as err:
            if self.best is None:  # the method cannot run on these knots at all
                raise
            # it refuses this knot set (too many knots, ...): a failed trial, keep the best
            self.refusals.append(f"{len(s)} knots: {err.reason}")
            return Trial(s, self.best.solution, dev.Measure.failed(len(s) - 1), np.inf,
                          "refused")
        mode, request = self._request(sol, s, t_abs, per_interval,
                                      dev.REPORT_REFINE_ROUNDS if final else dev.REFINE_ROUNDS,
                                      speed=final)
        m, _ = yield from self._asked(request)
        tr = Trial(s, sol, m, m.score(self.tol), mode)
        if self.best is None or better(tr, self.best):
            self.best = tr
        return tr

    # -------------------------------------------------------------- uniform

    def _local_score(self, prev: float | None, a: float, b: float) -> float:
        """Score (<= 1: within tolerance) of the interval [a, b], the method run on a local
        window (its neighbours prev and b + (b - a), never across a stop, where the tool is
        at rest; none for a method whose intervals depend on their ends alone,
        ``Method.local_support = 0``); inf when the method cannot run there."""
        later = self.stop_s[self.stop_s >= b - 1e-12]
        nxt = min(1.0, b + (b - a), float(later[0]) if later.size else 1.0)
        if self.method.local_support == 0:
            prev, nxt = None, b
        if prev is not None and np.any(np.abs(self.stop_s - a) <= 1e-12):
            prev = None
        window = ([prev] if prev is not None else []) + [a, b] + ([nxt] if nxt > b else [])
        s = np.array(window)
        try:
            if self.refuses_velocities:
                raise SolverError(Reason.NOT_APPLICABLE, "refused moving ends before")
            # the window's end velocities shape [a, b] only where they are its ends (a
            # method whose intervals depend on their ends alone); a neighbour's velocity does
            # not reach it, and an end at a stop or at the path's ends is at rest anyway
            sol, t_abs = self._run(s, exact_velocities=self.method.local_support == 0,
                                   memo=False)
        except SolverError as err:  # the method refuses moving ends: try it at rest
            try:
                sol, t_abs = self._run(s, memo=False)
            except SolverError:
                return np.inf
            # a method that is NOT_APPLICABLE with velocities but runs at rest (the
            # stop-at-every-knot ones) will refuse them on every window: skip the attempt
            self.refuses_velocities = self.refuses_velocities or err.not_applicable
        k = 1 if prev is not None else 0
        _, request = self._request(sol, s, t_abs, SEARCH_SAMPLES, intervals=[k])
        return (yield from self._asked(request))[0].score(self.tol)
