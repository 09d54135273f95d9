"""Jerk-limited motion with Ruckig (textbook §6), chained through the waypoints, as a Plan method.

Each segment between consecutive distinct waypoints is one Ruckig (community, package
``ruckig``) state-to-state solve under the joint velocity, acceleration and jerk limits. The
community version has no intermediate waypoints (``intermediate_positions`` would call
Ruckig's cloud API: never set here), so the segments are chained, each starting in the state
the previous one ended in.

Pass-through velocities (option ``pass_through``):

- 0 (default): without requested times, the velocity the TOPPRA solution
  (:mod:`solvers.optimal.toppra_method`) has at that waypoint, i.e. the time-optimal speed
  along the spline path (if TOPPRA fails, rule 1); with requested times in use, the
  velocity of the C2 cubic spline through the waypoints at those times (lecture eq. 12,
  clamped to the start / end velocities);
- 1: the lecture's heuristic velocities (eq. 11 rule: 0 where the slope changes sign, else
  the mean of the adjacent slopes; the requested times, or the limits' eq.-13 times),
  clipped to the limits;
- 2: stop at every waypoint.

Caller-given interior velocities replace these; all are multiplied by ``velocity_scale``.
The start and end velocities are the problem's, with accelerations 0.

Pass-through accelerations (option ``pass_through_acceleration`` = 1, default): with TOPPRA's
velocities, TOPPRA's acceleration at the waypoint (the mean of its two sides, as TOPPRA's
acceleration jumps at grid points; on the benchmark this makes the chain 10 % faster than
with zero accelerations); with requested times in use, the C2 cubic spline's (lecture eq. 12,
through the waypoints at those times); shrunk until the state is valid (|a| <= A and
|v| + a^2 / (2 J) <= V, so a jerk-limited ramp of a to or from 0 stays within V). Otherwise,
and with ``pass_through_acceleration`` = 0, the interior accelerations are 0.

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

from solvers import checks, timing
from solvers.interpolants.cubic_heuristic import heuristic_velocities as sign_rule_velocities
from solvers.interpolants.cubic_spline import spline_velocities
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


def heuristic_velocities(problem: Problem, points: np.ndarray,
                         times: np.ndarray | None = None) -> np.ndarray:
    """The lecture's heuristic pass-through velocities (the sign rule,
    :func:`solvers.interpolants.cubic_heuristic.heuristic_velocities`), clipped to the
    limits, ends 0. (m, dof). ``times`` (m,): the waypoint times; default: the limits'
    eq.-13 times."""
    vmax = problem.limits.max_velocity
    if times is None:
        h = timing.segment_durations(points, vmax, problem.limits.max_acceleration)
        times = np.concatenate([[0.0], np.cumsum(h)])
    zero = np.zeros(points.shape[1])
    v = sign_rule_velocities(np.asarray(times, dtype=float), points, zero, zero)
    return np.clip(v, -vmax, vmax)


def spline_states(points: np.ndarray, times: np.ndarray, v_start: np.ndarray,
                  v_end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations at the waypoints of the C2 cubic spline through them at
    ``times``, clamped to the end velocities (lecture eq. 11-12,
    :func:`solvers.interpolants.cubic_spline.spline_velocities`); end accelerations 0.
    Shapes (m, dof) x2."""
    t = np.asarray(times, dtype=float)
    vel = spline_velocities(t, points, v_start, v_end)
    h = np.diff(t)[:, None]
    acc = np.zeros_like(vel)  # 2 c2 of the eq.-10 cubic leaving each interior waypoint
    acc[1:-1] = (2.0 * (3.0 * np.diff(points, axis=0) / h - 2.0 * vel[:-1] - vel[1:]) / h)[1:]
    return vel, acc


def valid_accelerations(acc: np.ndarray, vel: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
                        jmax: np.ndarray) -> np.ndarray:
    """Accelerations shrunk so that every state (v, a) is one Ruckig accepts both as a target
    and as a start: |a| <= A and |v| + a^2 / (2 J) <= V (the velocity a jerk-limited ramp of
    a from or to 0 passes through, before arriving or after leaving)."""
    a = np.clip(acc, -amax, amax)
    room = np.maximum(vmax - np.abs(vel), 0.0)
    cap = np.sqrt(2.0 * jmax * room) * (1.0 - 1e-9)
    return np.sign(a) * np.minimum(np.abs(a), cap)


def _toppra_states(problem: Problem):
    """Velocities and accelerations (mean of both sides: TOPPRA's acceleration jumps at grid
    points) of the TOPPRA solution (default grid options) at the distinct waypoints,
    ``(v, a)`` each (m, dof), or None if TOPPRA fails."""
    from solvers.optimal import toppra_method

    try:
        path, _, timed = toppra_method.timing(problem)
    except SolverError:
        return None
    traj = timed.traj
    wt = traj.breaks[np.searchsorted(timed.grid, path.knots)]
    v = traj.evaluate(wt, 1)
    a = np.zeros_like(v)
    if len(wt) > 2:  # both one-sided limits at the interior waypoints (every one a break)
        b = traj.breaks
        right = np.clip(np.searchsorted(b, wt[1:-1], side="right") - 1, 1, traj.pieces - 1)
        a[1:-1] = 0.5 * (traj.piece_values(right - 1, b[right] - b[right - 1], 2)
                         + traj.piece_values(right, np.zeros(len(right)), 2))
    return np.clip(v, -problem.limits.max_velocity, problem.limits.max_velocity), a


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
    rule = int(problem.option("pass_through", 0))
    acc_toppra = None
    base = np.zeros((m, problem.dof))
    rule_text = "stop at every waypoint"
    if moving and m > 2:
        given = problem.velocities
        if given is not None and np.any(given[1:-1]):
            base[1:-1] = np.asarray(given, dtype=float)[keep][1:-1]
            rule_text = "caller-given pass-through velocities"
            if np.any(np.abs(base) > vmax * (1 + 1e-12)):
                raise SolverError(Reason.INFEASIBLE,
                                  "a given pass-through velocity exceeds its limit")
        elif rule == 0 and t_given is None:
            states = _toppra_states(problem)
            if states is not None:
                (base, acc_toppra), rule_text = states, "TOPPRA's velocity at each waypoint"
            else:
                base, rule_text = heuristic_velocities(problem, points), \
                    "heuristic velocities (TOPPRA failed)"
        elif rule == 0 and np.all(np.diff(t_given) > 0):
            base = spline_states(points, t_given, problem.start_velocity,
                                 problem.end_velocity)[0]
            rule_text = "velocities of the C2 spline through the waypoints at the requested times"
        elif rule in (0, 1):
            base = heuristic_velocities(problem, points, t_given)
            rule_text = "heuristic velocities" + (" from the requested times"
                                                  if t_given is not None else "")
    base = base * problem.option("velocity_scale", 1.0)
    base = np.clip(base, -vmax, vmax)
    base[0], base[-1] = problem.start_velocity, problem.end_velocity
    if not moving:
        base[:] = 0.0
    acc_base, acc_text = None, "accelerations 0 at the waypoints"
    if problem.option("pass_through_acceleration", 1) != 0 and moving and m > 2:
        if acc_toppra is not None:
            acc_base = valid_accelerations(acc_toppra, base, vmax, amax, jmax)
            acc_text = ("accelerations: TOPPRA's at each waypoint (mean of both sides), "
                        "made valid")
        elif t_given is not None and np.all(np.diff(t_given) > 0):
            acc = spline_states(points, t_given, problem.start_velocity,
                                problem.end_velocity)[1]
            acc_base = valid_accelerations(acc, base, vmax, amax, jmax)
            acc_text = ("accelerations of the C2 spline through the waypoints at the "
                        "requested times, made valid")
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
