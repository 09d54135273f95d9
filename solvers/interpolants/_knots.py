"""Knot times of the interpolants: given or derived (eq. 13), validated, fitted, cleaned up.

Shared by the methods that move through the waypoints at shared times; also the diagnostics
that report those times.

Not a method (no ``METHOD``). :func:`hermite_through` is the common body of the eq.-10
cubics (heuristic, spline, given velocities), :func:`start_through` the common start of every
method through shared waypoint times, :func:`fitted` the optional stretching of eq.-13
derived times (:func:`solvers.timing.fit_times`). Joint stacking lives with the trajectory
type (:func:`solvers.trajectory.stack_pieces`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from solvers.method import Option
from solvers.problem import Diagnostic, MotionType, Problem, Reason, Solution, SolverError
from solvers.trajectory import Trajectory, from_hermite, hold


def distinct_knots(times: np.ndarray, positions: np.ndarray,
                   velocities: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Drop knots that repeat the previous knot's time (zero-length segments, or shorter
    than 1e-12 of the duration).

    With derived times a zero-length segment only arises when the waypoint repeats the
    previous one (no joint moves), so dropping it loses nothing (a velocity given at the
    dropped twin is lost; at the end the last knot is kept, with the end velocity); the caller
    still reports the original waypoint times (the trajectory is at that waypoint then).
    """
    tol = 1e-12 * max(1.0, abs(float(times[-1]))) if len(times) else 0.0
    keep = np.concatenate([[True], times[1:] - times[:-1] > tol])
    if len(keep) > 2 and not keep[-1]:
        # a repeated last knot: keep it (it carries the end velocity), drop its twin before
        twin = int(np.flatnonzero(keep[:-1])[-1])
        if twin > 0:
            keep[twin], keep[-1] = False, True
    v = None if velocities is None else velocities[keep]
    return times[keep], positions[keep], v


def check_times(problem: Problem, times: np.ndarray) -> None:
    """Refuse times that are not finite and non-decreasing (validated upstream too)."""
    if times.shape != (len(problem.positions),):
        raise SolverError(Reason.INVALID_TIMES,
                          f"{len(times)} times for {len(problem.positions)} waypoints")
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
        raise SolverError(Reason.INVALID_TIMES, "waypoint times must be finite and increasing")
    if problem.times is None:  # derived: zero only for (numerically) repeated waypoints
        return
    moves = np.any(np.diff(problem.positions, axis=0) != 0, axis=1)
    bad = np.flatnonzero((np.diff(times) <= 0) & moves)
    if len(bad):
        raise SolverError(Reason.INVALID_TIMES, f"segment {int(bad[0])} has zero duration but its "
                          "waypoints differ (infinite velocity)")


def trivial(problem: Problem, times: np.ndarray) -> Trajectory | None:
    """The hold trajectory when there is nothing to interpolate (one waypoint or no time)."""
    q = problem.positions
    if len(q) == 1 or (times[-1] - times[0] <= 0.0 and np.all(q == q[0])):
        return hold(q[0])
    if problem.times is None and times[-1] - times[0] <= 1e-12:  # a sub-picosecond sliver
        return hold(q[-1])
    return None


def matrix(name: str, values: np.ndarray, unit: str, text: str) -> Diagnostic:
    """A matrix diagnostic; the shape is stated in the text."""
    values = np.asarray(values, dtype=float)
    return Diagnostic(name, values, unit, f"{text} (shape {tuple(values.shape)})")


def times_diagnostic(times: np.ndarray, derived: bool, scale: float = 1.0,
                     what: str = "waypoint times (the trajectory passes through the waypoints "
                                 "then)") -> list[Diagnostic]:
    """Waypoint times used, and how they were chosen."""
    how = "derived from the limits (per segment, the slowest joint)" if derived else "given"
    if scale != 1.0:
        how += (f", stretched (x{scale:.9g} overall, see segment_stretch) to respect the "
                "limits")
    times = np.asarray(times, dtype=float)
    out = [Diagnostic("waypoint_times", times, "s", f"{what}, {how}"),
           Diagnostic("segment_times", np.diff(times), "s", "duration of each segment")]
    if scale != 1.0:
        out.append(Diagnostic("time_scale", [scale], "",
                              "total duration / derived (or given) duration"))
    return out


#: options of the methods whose times may be stretched to respect the limits (see fitted)
FIT_OPTIONS: tuple[Option, ...] = (
    Option("fit_derived_times", "", 1.0, "when no times are given (derived per segment from "
           "the slowest joint, eq. 13), lengthen the segments that exceed the velocity or "
           "acceleration limits until they hold (1 = yes, 0 = no); reported as time_scale "
           "and segment_stretch"),
    Option("fit_given_times", "", 0.0, "also stretch caller-given times that violate the "
           "limits (1 = yes, 0 = keep the caller's times and let the check report the "
           "excess)"),
)


def knot_times(problem: Problem) -> tuple[np.ndarray, bool]:
    """The waypoint times to use and whether they were derived (eq. 13, slowest joint)."""
    from solvers.timing import waypoint_times

    problem.deadline.check()
    times = waypoint_times(problem)
    check_times(problem, times)
    return times, problem.times is None


def fitted(problem: Problem, build, times: np.ndarray, derived: bool
           ) -> tuple[Trajectory, np.ndarray, float, list[Diagnostic]]:
    """``build(times)``, stretched by :func:`solvers.timing.fit_times` when the options ask.

    Returns ``(trajectory, times used, stretch factor, diagnostics)``; the diagnostics say
    when stretching could not meet the limits.
    """
    from solvers.timing import fit_times

    name = "fit_derived_times" if derived else "fit_given_times"
    want = problem.option(name, 1.0 if derived else 0.0)
    if want not in (0.0, 1.0):
        raise SolverError(Reason.INVALID_OPTION, f"{name} must be 0 or 1, got {want}")
    if want:
        traj, used, r = fit_times(build, times, problem.limits, problem.deadline)
        k = float(used[-1] / times[-1]) if times[-1] > 0 else 1.0
        notes = []
        if k != 1.0:
            h0, h1 = np.diff(times), np.diff(used)
            with np.errstate(divide="ignore", invalid="ignore"):
                per = np.where(h0 > 0, h1 / np.where(h0 > 0, h0, 1.0), 1.0)
            notes.append(Diagnostic("segment_stretch", per, "",
                                    "factor each segment was lengthened by to respect the "
                                    "velocity and acceleration limits"))
        if r > 1.0 + 1e-9:
            notes.append(Diagnostic(
                "time_fit_incomplete", [r], "",
                f"stretching the times (x{k:.6g} overall) cannot bring the velocity and "
                f"acceleration within the limits (worst ratio {r:.6g}; e.g. a given velocity "
                "above the limit)"))
        return traj, used, k, notes
    return build(times), times, 1.0, []


def start_through(problem: Problem, name: str
                  ) -> tuple[np.ndarray, bool, Solution | None]:
    """Common start of the methods that pass through (or near) every waypoint at shared
    times: coordinated only, the knot times (given, or derived by eq. 13), and the hold
    Solution when there is nothing to interpolate.

    Returns ``(times (n,), derived, held)``; ``held`` is None when there is motion.
    """
    require_coordinated(problem, name)
    times, derived = knot_times(problem)
    still = trivial(problem, times)
    held = None if still is None else Solution(still, times_diagnostic(times, derived),
                                               waypoint_times=times)
    return times, derived, held


def hermite_through(problem: Problem, name: str,
                    rule: Callable[[np.ndarray, np.ndarray, np.ndarray | None], np.ndarray],
                    text: str, reported: np.ndarray | None = None) -> Solution:
    """The cubic of eq. 10 through every waypoint with the pass-through velocities of
    ``rule``, on fitted times (see :func:`fitted`); the shared body of the cubic methods.

    Parameters
    ----------
    rule : (times (k,), positions (k, dof), given velocities (k, dof) or None) -> (k, dof)
        Velocities at the distinct knots (see :func:`distinct_knots`), rad/s.
    text : description of the ``pass_through_velocities`` diagnostic
    reported : values of that diagnostic instead of ``rule``'s on the times used
    """
    q = np.asarray(problem.positions, dtype=float)
    given = None if problem.velocities is None else np.asarray(problem.velocities, float)
    times, derived, held = start_through(problem, name)
    if held is not None:
        return held

    def knots(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tk, qk, vk = distinct_knots(t, q, given)
        return tk, qk, rule(tk, qk, vk)

    problem.deadline.check()
    traj, used, k, notes = fitted(problem, lambda t: from_hermite(*knots(t)), times, derived)
    values = knots(used)[2] if reported is None else reported
    diags = times_diagnostic(used, derived, k) + notes + [
        matrix("pass_through_velocities", values, "rad/s", text)]
    return Solution(traj, diags, waypoint_times=used)


def require_coordinated(problem: Problem, name: str) -> None:
    if problem.motion != MotionType.COORDINATED:
        raise SolverError(
            Reason.NOT_APPLICABLE, f"{name} moves every joint through the shared waypoint "
            f"times (coordinated); the {problem.motion.value} motion type does not apply (use "
            "trapezoid, sinusoidal or linear)", not_applicable=True)
