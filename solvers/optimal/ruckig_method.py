"""Jerk-limited motion with Ruckig (textbook §6), chained through the waypoints, as a Plan method.

Each segment between consecutive distinct waypoints is one Ruckig (community, package
``ruckig``) state-to-state solve under the joint velocity, acceleration and jerk limits. The
community version has no intermediate waypoints (``intermediate_positions`` would call
Ruckig's cloud API: never set here), so the segments are chained, each starting in the state
the previous one ended in.

The velocities and accelerations the chain passes the waypoints in (options ``pass_through``,
``pass_through_acceleration``, ``velocity_scale``): :mod:`solvers.optimal.ruckig_states`.

If a segment fails or its exact extrema exceed a limit, the interior velocities and
accelerations are scaled down (x0.8, ..., down to 0, i.e. stopping) until every segment is
feasible; the factor is reported.

Requested waypoint times (coordinated motion, option ``use_times`` = 1): each segment's
duration is given to Ruckig as its ``minimum_duration``, so a segment lasts as requested when
the limits allow and longer otherwise (listed in the ``requested_times`` diagnostic); with
``use_times`` = 0, or without times, every segment is time-optimal.

Motion types: coordinated -> ``Synchronization.Time`` (all joints start and arrive together);
simultaneous -> ``Synchronization.No`` (all start together, each as fast as it can; it stops
at every waypoint, since a joint arriving early can only wait at rest); axis by axis -> one
joint at a time, each rest to rest, the others holding.

Exact output: inside a Ruckig phase the jerk is constant, so each joint is a cubic. The
trajectory's pieces are the union of every joint's phase boundaries; each piece's cubic is
[p, v, a/2, j/6] at its start, integrated from the joint's phase start with the phase's jerk,
every piece end checked, each segment's end against ``at_time``
(:mod:`solvers.optimal.ruckig_pieces`, all segments at once).

Ruckig leaves the geometric path between the waypoints; the diagnostics give the largest
joint-space (Euclidean, rad) distance of the trajectory from the polyline through the
waypoints, and from the spline path TOPPRA uses (nearest of 2n sampled points of that
segment's spline arc, so an over-estimate by at most the squared half sample spacing over
twice the distance), both over n = 200 samples of each segment (fewer, down to 16, when
there are more than 100 segments).
"""

from __future__ import annotations

import time

import numpy as np
import ruckig

from solvers import checks
from solvers.method import Method, Option
from solvers.optimal.path import (
    check_end_velocities,
    distinct_waypoints,
    path_parameter,
    validate_limits,
)
from solvers.optimal.ruckig_pieces import (  # noqa: F401  (re-exported for direct callers)
    exact_chain,
    exact_trajectory,
    ruckig_segment,
)
from solvers.optimal.ruckig_states import pass_through_states
from solvers.problem import Diagnostic, MotionType, Problem, Reason, Solution, SolverError
from solvers.trajectory import Trajectory, hold

#: relative excess over a limit that makes a segment count as overshooting
OVERSHOOT_RTOL = 1e-9
#: samples per segment of the path-deviation measure (fewer, down to 16, beyond
#: DEVIATION_BUDGET samples in all)
DEVIATION_SAMPLES = 200
DEVIATION_BUDGET = 20_000
_SCALES = (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)


def _sync(motion: MotionType):
    return ruckig.Synchronization.Time if motion == MotionType.COORDINATED \
        else ruckig.Synchronization.No


def piece_extrema(traj: Trajectory, measured: checks.Measured | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact peak |v|, |a|, |j| per joint (:mod:`solvers.peaks`, through ``measured`` when
    given: the central checks then reuse them). Shapes (dof,) x3."""
    measured = measured or checks.Measured(traj)
    return tuple(measured.peaks(d)[0] for d in (1, 2, 3))


def _chain(problem, points, vel, vmax, amax, jmax, min_durations=None, acc=None):
    """Solve every segment. Returns (parts, per-solve times, segment end times (m,)).

    ``min_durations`` (m - 1,) s or None: Ruckig's ``minimum_duration`` per segment.

    Raises SolverError when a segment fails.
    """
    parts, times, ends = [], [], [0.0]
    rtrajs = []  # the segments of a synchronised chain, built at once by exact_chain
    counted = 0  # parts whose durations are in ends[-1]
    dof = problem.dof
    for i in range(len(points) - 1):
        problem.deadline.check()
        if problem.motion == MotionType.AXIS_BY_AXIS:
            for d in range(dof):
                if points[i + 1, d] == points[i, d]:
                    continue
                start = time.perf_counter()
                rt, res = ruckig_segment([points[i, d]], [0.0], [points[i + 1, d]], [0.0],
                                         vmax[d:d + 1], amax[d:d + 1], jmax[d:d + 1])
                times.append(time.perf_counter() - start)
                _raise_if_error(res, i, d)
                one = exact_trajectory(rt, 1)
                state = points[i].copy()
                state[:d] = points[i + 1, :d]  # the joints before d have arrived
                full = np.zeros((one.pieces, 4, dof))
                full[:, 0, :] = state
                full[:, :, d] = one.poly[:, :, 0]
                parts.append(Trajectory(one.breaks, full))
        else:
            start = time.perf_counter()
            try:
                rt, res = ruckig_segment(points[i], vel[i], points[i + 1], vel[i + 1], vmax,
                                         amax, jmax, _sync(problem.motion),
                                         None if min_durations is None else min_durations[i],
                                         None if acc is None else acc[i],
                                         None if acc is None else acc[i + 1])
            except ruckig.RuckigError as err:
                raise SolverError(Reason.INFEASIBLE, f"Ruckig rejected segment {i}: "
                                  f"{str(err).strip().splitlines()[0]}") from err
            times.append(time.perf_counter() - start)
            _raise_if_error(res, i, None)
            rtrajs.append(rt)
            ends.append(ends[-1] + float(rt.duration))
            continue
        t_end = ends[-1]
        for p in parts[counted:]:  # same order of additions as Trajectory.concatenate
            t_end += p.duration
        ends.append(t_end)
        counted = len(parts)
    if rtrajs:
        parts.append(exact_chain(rtrajs, dof))
    if not parts:
        parts.append(hold(points[0], 0.0))
    return parts, times, np.array(ends)


def _spline_path(problem: Problem):
    """The clamped spline path TOPPRA uses through the waypoints (the same path through the
    distinct ones), remembered from TOPPRA's solve in the same Plan."""
    from solvers.optimal import toppra_method

    return toppra_method.prepared(problem.positions, problem.start_velocity,
                                  problem.end_velocity, None, path_parameter(problem))[0]


def _raise_if_error(res, segment: int, joint) -> None:
    if res not in (ruckig.Result.Working, ruckig.Result.Finished):
        who = "" if joint is None else f", joint {joint}"
        raise SolverError(Reason.INFEASIBLE, f"Ruckig failed on segment {segment}{who}: {res.name}")


def _deviation(traj: Trajectory, seg_times: np.ndarray, points: np.ndarray, path) -> tuple:
    """Max distance (rad) from the polyline and from the spline path, and where; every
    segment at once (the first segment attaining a maximum wins)."""
    m = len(points) - 1
    if m < 1:
        return (0.0, 0.0), (0.0, 0.0)
    per = int(np.clip(DEVIATION_BUDGET // max(m, 1), 16, DEVIATION_SAMPLES))
    frac = np.linspace(0.0, 1.0, per)
    t = seg_times[:-1, None] + (seg_times[1:] - seg_times[:-1])[:, None] * frac  # (m, per)
    t[:, -1] = seg_times[1:]
    q = traj.evaluate(t.ravel()).reshape(m, per, -1)
    a, ab = points[:-1, None, :], (points[1:] - points[:-1])[:, None, :]
    w = np.clip(np.sum((q - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-300),
                0.0, 1.0)
    d_line = np.linalg.norm(q - (a + w[..., None] * ab), axis=2)
    k = int(np.argmax(d_line))
    worst_line = (float(d_line.flat[k]), float(t.flat[k])) if d_line.flat[k] > 0 else (0.0, 0.0)
    worst_spline = (0.0, 0.0)
    if path is not None and path.spline is not None:
        sfrac = np.linspace(0.0, 1.0, 2 * per)
        s = path.knots[:-1, None] + (path.knots[1:] - path.knots[:-1])[:, None] * sfrac
        s[:, -1] = path.knots[1:]
        curve = path(s.ravel()).reshape(m, 2 * per, -1)
        d_sp = np.empty((m, per))
        step = max(1, 1_000_000 // (2 * per * per))  # segments per block of distances
        for i in range(0, m, step):
            qb, cb = q[i:i + step], curve[i:i + step]
            cross = np.matmul(qb, np.swapaxes(-2.0 * cb, 1, 2))  # -2 q.c
            cross += np.sum(cb * cb, axis=2)[:, None, :]
            d2 = np.sum(qb * qb, axis=2) + np.min(cross, axis=2)  # min over c of |q - c|^2
            d_sp[i:i + step] = np.sqrt(np.maximum(d2, 0.0))
        k = int(np.argmax(d_sp))
        if d_sp.flat[k] > 0:
            worst_spline = (float(d_sp.flat[k]), float(t.flat[k]))
    return worst_line, worst_spline


def solve(problem: Problem) -> Solution:
    lim = problem.limits
    vmax = np.asarray(lim.max_velocity, dtype=float)
    amax = np.asarray(lim.max_acceleration, dtype=float)
    jmax = np.asarray(lim.max_jerk, dtype=float)
    if np.any(np.isinf(jmax)):
        j = int(np.argmax(np.isinf(jmax)))
        raise SolverError(Reason.NOT_APPLICABLE,
                          f"Ruckig needs a jerk limit for every joint (joint "
                          f"{j} has none): give max_jerk", not_applicable=True)
    validate_limits(lim, ("max_velocity", "max_acceleration", "max_jerk"))
    check_end_velocities(problem.start_velocity, problem.end_velocity, vmax)
    keep, index = distinct_waypoints(problem.positions)
    points = problem.positions[keep]
    moving = problem.motion == MotionType.COORDINATED
    if not moving and (np.any(problem.start_velocity) or np.any(problem.end_velocity)):
        raise SolverError(Reason.NOT_APPLICABLE,
                          f"{problem.motion.value} motion starts and ends at "
                          "rest here: non-zero start / end velocities need coordinated motion",
                          not_applicable=True)
    if len(points) == 1 and not (np.any(problem.start_velocity) or np.any(problem.end_velocity)):
        return Solution(hold(points[0], 0.0), [Diagnostic("path", text="zero-length path: a "
                        "zero-duration hold")], waypoint_times=np.zeros(len(problem.positions)))
    if len(points) == 1:  # from the start state back to the same point with the end velocity
        points = np.vstack([points, points])
        index = np.zeros(len(problem.positions), dtype=int)
    m = len(points)
    min_durations, t_given = None, None
    if (problem.times is not None and moving and problem.option("use_times", 1) != 0
            and len(problem.times) == len(problem.positions)):
        t_given = np.asarray(problem.times, dtype=float)[keep]
        if len(t_given) == m and np.all(np.diff(t_given) >= 0):
            min_durations = np.diff(t_given)
        else:
            t_given = None
    base, acc_base, rule_text, acc_text = pass_through_states(problem, points, keep, t_given)
    last_err = None
    start = time.perf_counter()
    for scale in _SCALES:
        vel = base.copy()
        vel[1:-1] *= scale
        try:
            parts, seg_times, seg_end = _chain(problem, points, vel, vmax, amax, jmax,
                                               min_durations,
                                               None if acc_base is None else acc_base * scale)
        except SolverError as err:
            last_err = err
            continue
        traj = Trajectory.concatenate(parts)
        measured = checks.Measured(traj)
        pv, pa, pj = piece_extrema(traj, measured)
        tol = 1.0 + OVERSHOOT_RTOL
        if np.all(pv <= vmax * tol) and np.all(pa <= amax * tol) and np.all(pj <= jmax * tol):
            break
        last_err = SolverError(Reason.INFEASIBLE, "a Ruckig segment exceeds a limit "
                               f"(peaks v {pv}, a {pa}, j {pj})")
    else:
        raise last_err
    chain_time = time.perf_counter() - start
    seg_end[-1] = traj.duration
    waypoint_times = seg_end[index]
    path = (_spline_path(problem) if m > 1 and np.ptp(points, axis=0).any() else None)
    if problem.knots is None:
        (dl, tl), (dsp, tsp) = _deviation(traj, seg_end, points, path)
        deviation = [
            Diagnostic("deviation_from_polyline", [dl], "rad",
                       "max Euclidean joint-space distance from the straight segments between "
                       f"the waypoints (at t = {tl:.6g} s)"),
            Diagnostic("deviation_from_spline_path", [dsp], "rad",
                       "max Euclidean joint-space distance from the clamped spline path TOPPRA "
                       f"uses (nearest point of the same segment's arc; at t = {tsp:.6g} s)")]
    else:  # on Cartesian knots the tool's own deviation from the path is measured instead
        deviation = [Diagnostic("deviation_from_spline_path", text="on Cartesian knots: see "
                                "cartesian_deviation (the tool's distance from the path)")]
    diags = [
        Diagnostic("pass_through_rule", text=rule_text + "; " + acc_text),
        Diagnostic("pass_through_accelerations",
                   (np.zeros_like(vel) if acc_base is None else acc_base * scale).tolist(),
                   "rad/s^2", "per distinct waypoint (rows) and joint"),
        Diagnostic("pass_through_velocities", vel.tolist(), "rad/s",
                   "per distinct waypoint (rows) and joint"),
        Diagnostic("velocity_scale_applied", [scale], "",
                   "factor on the interior pass-through velocities and accelerations needed "
                   "for every segment to be feasible and within the limits"),
        Diagnostic("synchronization", text={MotionType.COORDINATED: "Time",
                                            MotionType.SIMULTANEOUS: "None (per joint)",
                                            MotionType.AXIS_BY_AXIS: "one joint at a time"}
                   [problem.motion]),
        Diagnostic("segment_durations", np.diff(seg_end).tolist(), "s"),
        *deviation,
        Diagnostic("ruckig_solve_time_per_segment", seg_times, "s"),
        Diagnostic("ruckig_chain_time", [chain_time], "s"),
        Diagnostic("peaks", [pv.tolist(), pa.tolist(), pj.tolist()], "",
                   "exact per-piece extrema per joint; rows: velocity (rad/s), acceleration "
                   "(rad/s^2), jerk (rad/s^3)"),
    ]
    if min_durations is not None:
        late = np.nonzero(np.diff(seg_end) > min_durations * (1 + 1e-9) + 1e-12)[0]
        diags.append(Diagnostic("requested_times", late.tolist(), "", "the requested segment "
                                "durations are Ruckig's minimum_duration; the listed segments "
                                "need longer than requested under the limits"
                                if len(late) else "the requested segment durations are met "
                                "(Ruckig's minimum_duration)"))
    elif problem.times is not None:
        diags.append(Diagnostic("note", text="the requested waypoint times are not used "
                                "(use_times = 0, or not coordinated motion): Ruckig gives the "
                                "time-optimal jerk-limited timing"))
    return Solution(traj, diags, waypoint_times=waypoint_times, measured=measured)


METHOD = Method(
    name="ruckig",
    description="Jerk-limited time-optimal segments (Ruckig community) chained through the "
    "waypoints with TOPPRA's pass-through velocities; exact cubic pieces.",
    source="textbook §6; ruckig 0.19.4 (Berscheid & Kröger 2021)",
    solve=solve,
    options=(
        Option("pass_through", "", 0, "interior velocities: 0 = TOPPRA's, 1 = heuristic, "
               "2 = stop"),
        Option("velocity_scale", "", 1.0, "factor on the interior pass-through velocities"),
        Option("pass_through_acceleration", "", 1, "1 = TOPPRA's (pass_through 0) or, with "
               "requested times, the C2 spline's acceleration at each waypoint, made valid; "
               "0 = zero"),
        Option("use_times", "", 1, "1 = requested waypoint times are each segment's minimum "
               "duration (coordinated motion), 0 = ignore them (time-optimal)"),
    ),
    reuses_knots_of="toppra",  # through the knots, with TOPPRA's velocities
    builds_on="toppra",  # its path, grid and timing (toppra_method.prepared, time_path)
)
