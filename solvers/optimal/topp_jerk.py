"""Jerk-limited time-optimal timing of the toppra path, with CasADi / IPOPT (textbook §6).

Path: the very path ``toppra`` times (:mod:`solvers.optimal.path`: the clamped chord-length
cubic spline q(s) through the waypoints; for Cartesian requests the spline through the IK
knots), so its Cartesian bound carries over unchanged. Only the timing s(t) differs.

Problem: the minimum duration of s(t) under the joint velocity, acceleration and jerk limits
(q_dot = q' sd, q_ddot = q'' sd^2 + q' sdd, q_dddot = q''' sd^3 + 3 q'' sd sdd + q' sddd),
with the requested start / end velocities and zero start / end acceleration, discretised on a
grid of the path as in :mod:`solvers.optimal.topp_jerk_nlp` (a quartic s(t) per grid interval,
the limits imposed exactly at the grid points, at the middle of every interval and inside the
end intervals at rest; the rows and their bounds in :mod:`solvers.optimal.topp_jerk_rows`) and
solved by IPOPT. It is non-convex (TOPP3, Pham & Pham 2017); IPOPT returns a local optimum.
The automatic grid's point count is rounded up to a multiple of ``GRID_BUCKET``: the NLP and
its derivatives are built once per grid size, joints per point and joint count (per thread),
and problems of one size share them.

Start point: toppra's profile (:func:`solvers.optimal.toppra_method.run_toppra`) on the same
grid, its path acceleration averaged onto the grid points and each interval's time
2 ds / (sd_i + sd_i+1), slowed down in time (sd / lambda, sdd / lambda^2, h * lambda) until it
is within every limit at every constrained point (jerk-feasible).

Remedies, each round re-solving from the previous solution and its multipliers (carried by
row: group, grid point or interval, joint):

- the joints carrying the rows at each point (``joints_per_point``) are re-chosen from every
  joint's exact values when one left out exceeds a limit (one more per point when that
  happens twice in a row);
- between the constrained points the trajectory can exceed a limit slightly: its peaks per
  piece are measured (dense samples refined by Newton steps) and the bounds of that interval
  and joint are tightened by the ratio (in a round that re-chooses only when the left-out
  rows are exceeded by less than ``TIGHTEN_MISSED_BELOW``: a solution further off is no
  measure, and tightening from it makes the re-solve slow).

An excess that slowing the whole profile down in time by at most ``1 + SCALE_COST`` removes
(ends at rest; velocity / lambda, acceleration / lambda^2, jerk / lambda^3, so an excess in
jerk costs a third of one in velocity) is removed that way, exactly, instead of another solve,
whichever joint it is in (reported as ``final_time_scale``); so is whatever remains after
``MAX_ROUNDS`` or a failed re-solve, with a note. With a moving end that is not possible: what
remains is reported. The plan's dense check has the last word.
Each IPOPT solve has a wall-time cap (option ``time_cap``) and polls the deadline every
iteration. Failure of the first solve: ``INFEASIBLE`` (the message says when the time cap
stopped it), naming the most violated constraint (kind, grid point or interval, joint).
Without any finite jerk limit the method is NOT_APPLICABLE (toppra's is the answer).

Ends: at rest the tangent q'(end) is zero, so v = a = 0 gives zero joint acceleration. With a
non-zero end velocity the path's curvature fixes the joint acceleration's normal part
q''_perp sd^2 there; the path acceleration is then the one making |q_ddot| smallest
(reported as ``end_acceleration``; the dense check then reports the acceleration step).
"""

from __future__ import annotations

import time

import numpy as np

from solvers.method import Method, Option
from solvers.optimal import topp_jerk_nlp as nlp
from solvers.optimal import topp_jerk_pieces as pieces
from solvers.optimal import topp_jerk_rows as rows
from solvers.optimal import toppra_method
from solvers.optimal.certificate import constant_accel_duration
from solvers.optimal.path import (
    SplinePath,
    build_path,
    check_end_velocities,
    grid_options,
    make_grid,
    path_parameter,
    validate_limits,
)
from solvers.problem import Diagnostic, MotionType, Problem, Reason, Solution, SolverError
from solvers.trajectory import hold

#: a peak counts as exceeding when above limit * (1 - LIMIT_MARGIN); bounds are tightened to
#: limit / peak * (1 - 2 LIMIT_MARGIN)
LIMIT_MARGIN = 1e-6
#: relative excess of a left-out joint at a constrained point that re-chooses the joints
SELECT_TOL = 1e-7
#: below this excess of a left-out joint the bounds are tightened in the same round too; a
#: larger one leaves a solution too far off to measure the peaks on (its re-solve is slow)
TIGHTEN_MISSED_BELOW = 5e-2
MAX_ROUNDS = 12
#: an excess that slowing the whole profile down in time by at most 1 + SCALE_COST removes is
#: removed that way instead of another solve (ends at rest only): the duration grows by at
#: most this fraction, less than another solve would save of it
SCALE_COST = 2e-3
#: the automatic grid has at most this many points (IPOPT's time grows with it); paths with
#: more than half as many distinct waypoints are not applicable unless grid_points is set
MAX_AUTO_GRID_POINTS = 400
#: the automatic grid's point count is rounded up to a multiple of this, so that problems of
#: one size share the NLP built for that grid size (:func:`topp_jerk_nlp.solver`)
GRID_BUCKET = 8
_OK_STATUS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def end_accelerations(path: SplinePath) -> tuple[float, float]:
    """Path accelerations at the ends: 0 at rest; with a non-zero end velocity, the one that
    makes the joint acceleration q'' sd^2 + q' sdd smallest (least squares)."""
    out = []
    for s, sd in ((0.0, path.sd_start), (path.length, path.sd_end)):
        if sd == 0.0:
            out.append(0.0)
            continue
        d1, d2 = path(np.array([s]), 1)[0], path(np.array([s]), 2)[0]
        out.append(float(-np.dot(d1, d2) * sd**2 / np.dot(d1, d1)))
    return out[0], out[1]


def check_ends(path: SplinePath, a_ends, limits) -> None:
    """At an end with a non-zero velocity, sd and sdd are fixed: so are the joint accelerations
    there, and the joint jerks q3 sd^3 + 3 q2 sd sdd + q1 sddd (q1, q2, q3: the path's
    derivatives) share one free sddd. Raise INFEASIBLE, naming the end and the joints, when the
    accelerations exceed a limit or no sddd keeps every jerk within its limit."""
    _, amax, jmax = limits
    for name, s, sd, sdd, point in (("start", 0.0, path.sd_start, a_ends[0], 0),
                                    ("end", path.length, path.sd_end, a_ends[1], -1)):
        if sd == 0.0:
            continue
        at = np.array([s])
        d1, d2 = path(at, 1)[0], path(at, 2)[0]
        acc = d2 * sd**2 + d1 * sdd
        if np.any(np.abs(acc) > amax * (1.0 + 1e-9)):
            j = int(np.argmax(np.abs(acc) / amax))
            raise SolverError(Reason.INFEASIBLE, f"at the {name} (grid point {point}) the "
                              "requested "
                              f"velocity and the path's curvature give joint {j} an "
                              f"acceleration of {acc[j]:.4g} rad/s^2, over its limit "
                              f"{amax[j]:.4g}: lower the {name} velocity")
        piece = 0 if point == 0 else len(path.knots) - 2
        fixed = 6.0 * path.spline.c[0][piece] * sd**3 + 3.0 * d2 * sd * sdd
        moves = d1 != 0.0
        safe = np.where(moves, d1, 1.0)
        ends = np.stack([(-jmax - fixed) / safe, (jmax - fixed) / safe])
        lo = np.where(moves, ends.min(axis=0), -np.inf)
        hi = np.where(moves, ends.max(axis=0), np.inf)
        stuck = ~moves & (np.abs(fixed) > jmax)
        if stuck.any() or lo.max() > hi.min():
            j1 = int(np.argmax(stuck)) if stuck.any() else int(np.argmax(lo))
            j2 = int(np.argmin(hi))
            raise SolverError(Reason.INFEASIBLE, f"at the {name} (grid point {point}) the "
                              "requested "
                              "velocity fixes the path velocity and acceleration; no path jerk "
                              f"keeps the jerk of joint {j1} and of joint {j2} within their "
                              f"limits ({jmax[j1]:.4g}, {jmax[j2]:.4g} rad/s^3) at once: lower "
                              f"the {name} velocity or raise the jerk limits")


def warm_start(sd: np.ndarray, a_ends, full: tuple, bounds: rows.Bounds):
    """(x0, x at lambda = 1, lambda) from toppra's sd on the grid (module doc)."""
    ds = full[0]
    u = np.diff(sd**2) / (2.0 * ds)
    a = np.concatenate([[a_ends[0]], 0.5 * (u[:-1] + u[1:]), [a_ends[1]]])
    h = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
    x = np.concatenate([sd, a, h])
    lam = rows.slowdown_to(nlp.values(x, full, len(ds))[:-1], bounds)
    return in_time(x, len(ds), lam), x, lam


def in_time(x: np.ndarray, n: int, lam: float) -> np.ndarray:
    """x slowed down in time by lambda: v / lambda, a / lambda^2, h * lambda (the position
    residuals of :func:`topp_jerk_nlp.quartic` stay zero)."""
    v, a, h = nlp.split(x, n)
    return np.concatenate([v / lam, a / lam**2, h * lam])


def _slowdown(peaks) -> float:
    """The time factor lambda >= 1 that brings every peak (velocity, acceleration, jerk ratios
    to the limits, which scale by 1 / lambda, 1 / lambda^2, 1 / lambda^3) within its limit."""
    grow = 1.0 + 2.0 * LIMIT_MARGIN
    return max(1.0, *(float(r.max() * grow) ** (1.0 / p)
                      for r, p in zip(peaks, (1, 2, 3), strict=True)))


def _slowed(x: np.ndarray, n: int, peaks) -> tuple[float, np.ndarray]:
    """(lambda, x slowed down in time by lambda = :func:`_slowdown`); exact: the path and the
    quartics are unchanged (ends at rest only, as the end velocities scale too)."""
    lam = _slowdown(peaks)
    return lam, in_time(x, n, lam)


def _check_problem(problem: Problem) -> None:
    if problem.motion != MotionType.COORDINATED:
        raise SolverError(Reason.NOT_APPLICABLE, "topp_jerk times one geometric path for all "
                          "joints "
                          "together: it applies to coordinated motion only", not_applicable=True)
    validate_limits(problem.limits)
    jmax = np.asarray(problem.limits.max_jerk, dtype=float)
    bad = ~(jmax > 0.0)
    if bad.any():
        j = int(np.argmax(bad))
        raise SolverError(Reason.INVALID_ARGUMENT, f"max_jerk of joint {j} is {float(jmax[j])}: it "
                          "must be positive (or unlimited)")
    if not np.any(np.isfinite(jmax)):
        raise SolverError(Reason.NOT_APPLICABLE, "no jerk limit given: the time-optimal timing of "
                          "this path is toppra's", not_applicable=True)
    check_end_velocities(problem.start_velocity, problem.end_velocity,
                         problem.limits.max_velocity)


def solve(problem: Problem) -> Solution:
    _check_problem(problem)
    lim = problem.limits
    limits = tuple(np.asarray(x, dtype=float) for x in
                   (lim.max_velocity, lim.max_acceleration, lim.max_jerk))
    vmax, amax, jmax = limits
    path = build_path(problem.positions, problem.start_velocity, problem.end_velocity,
                      path_parameter(problem))
    if path.spline is None:
        return Solution(hold(path.points[0], 0.0),
                        [Diagnostic("path", text="zero-length path: a zero-duration hold")],
                        waypoint_times=np.zeros(len(problem.positions)))
    start = time.perf_counter()
    grid = make_grid(path, max_error=problem.option("max_error", 2e-2),
                     max_step=problem.option("max_step", 0.5),
                     min_points=int(problem.option("min_grid_points", 100)),
                     points=int(problem.option("grid_points", 0)))
    if int(problem.option("grid_points", 0)) <= 0 and len(grid) > MAX_AUTO_GRID_POINTS:
        if len(path.knots) > MAX_AUTO_GRID_POINTS // 2:
            raise SolverError(Reason.NOT_APPLICABLE, f"{len(path.knots)} distinct waypoints: more "
                              f"than topp_jerk solves on its automatic grid (at most "
                              f"{MAX_AUTO_GRID_POINTS // 2}; option grid_points forces a "
                              "grid)", not_applicable=True)
        grid = make_grid(path, points=MAX_AUTO_GRID_POINTS)
    elif int(problem.option("grid_points", 0)) <= 0:  # a shape solved before: its NLP is built
        grid = make_grid(path, points=-(-len(grid) // GRID_BUCKET) * GRID_BUCKET)
    n, dof = len(grid) - 1, path.dof
    k = int(min(max(problem.option("joints_per_point", 2), 1), dof))
    pdata = nlp.PathData.of(path, grid)
    full = pdata.select()
    a_ends = end_accelerations(path)
    check_ends(path, a_ends, limits)
    ends = ((path.sd_start, path.sd_end), a_ends)
    time_cap = problem.option("time_cap", 2.0)
    problem.deadline.check()
    sd_t, _ = toppra_method.run_toppra(toppra_method.toppra_path(path), grid, vmax, amax,
                                       path.sd_start, path.sd_end)
    if sd_t is None:
        raise SolverError(Reason.INFEASIBLE, "toppra finds no timing of the path on the "
                          f"{n + 1}-point grid even without the jerk limit (the toppra "
                          "method's message says where)")
    toppra_duration = constant_accel_duration(grid, sd_t**2)
    bounds = rows.Bounds(n, limits, (path.sd_start == 0.0, path.sd_end == 0.0))
    x, x_ref, slowdown = warm_start(sd_t, a_ends, full, bounds)
    pt, iv = rows.choose(rows.ratios(nlp.values(x_ref, full, n)[:-1], bounds), k)
    iterations, lam, remains, rounds, reselections, last_missed = 0, None, "", 0, 0, False
    solved = x  # the last solution of IPOPT (before any slowing down)
    at_rest = path.sd_start == 0.0 and path.sd_end == 0.0
    time_scale, peaks = 1.0, None
    for rounds in range(1, MAX_ROUNDS + 1):  # noqa: B007 (reported)
        problem.deadline.check()
        lbx, ubx, lbg, ubg = bounds.nlp(n, pdata.d1, ends, pt, iv)
        x_new, stats, lam_new = nlp.run(n, k, pdata.select(pt, iv), x, lbx, ubx, lbg, ubg,
                                        time_cap, problem.deadline, lam)
        iterations += int(stats.get("iter_count", 0))
        problem.deadline.check()
        status = str(stats.get("return_status", ""))
        if status not in _OK_STATUS:
            where = rows.locate(nlp.values(x_new, full, n)[:-1], bounds)
            why = (f"stopped at its time cap of {time_cap:g} s" if stats["stopped"]
                   == "time cap" else f"IPOPT status {status}")
            if rounds == 1:
                raise SolverError(Reason.INFEASIBLE, f"no jerk-limited timing of the path found on "
                                  f"the {n + 1}-point grid ({why}); most violated: {where}")
            remains = (f"a re-solve failed ({why}; most violated: {where}); the previous "
                       "solution is returned")
            break
        x = solved = x_new
        lam = lam_new
        values = nlp.values(x, full, n)[:-1]
        ratios = rows.ratios(values, bounds)
        over = max(float(r.max()) for r in ratios) - 1.0
        missed = over > SELECT_TOL
        v, a, h = nlp.split(x, n)
        traj = pieces.compose(path, grid, v, a, h)
        absolute = pieces.piece_peaks(traj)
        peaks = [pk / cap for pk, cap in zip(absolute, limits, strict=True)]
        worst = max(float(r.max()) for r in peaks)
        if not missed and worst <= 1.0 - LIMIT_MARGIN:
            remains = ""
            break
        if at_rest and _slowdown(peaks) <= 1.0 + SCALE_COST:  # peaks: every joint
            time_scale, x = _slowed(x, n, peaks)
            remains = ""
            break
        remains = (f"after {rounds} solves a limit is still exceeded between the constrained "
                   f"points by {worst - 1.0:.2e} (relative)") if worst > 1.0 or missed else ""
        if missed:  # a left-out joint exceeds a limit: re-choose
            reselections += 1
            if last_missed and k < dof:  # the joints compete for the rows: one more per point
                k += 1
        if over <= TIGHTEN_MISSED_BELOW:
            bounds.tighten(absolute, rows.constrained_tops(values, v, pdata.d1, bounds),
                           LIMIT_MARGIN)
        last_missed = missed
        new_pt, new_iv = rows.choose(ratios, k, peaks)
        lam = (lam[0], rows.carry_multipliers(lam[1], rows.row_keys(pt, iv, dof),
                                              rows.row_keys(new_pt, new_iv, dof)))
        pt, iv = new_pt, new_iv
    if remains and at_rest and peaks is not None:
        time_scale, x = _slowed(x, n, peaks)
        remains += (f"; it is slowed down in time by {time_scale:.6g} so that it stays within "
                    "every limit")
    v, a, h = nlp.split(x, n)
    traj = pieces.compose(path, grid, v, a, h)
    solve_time = time.perf_counter() - start
    duration = traj.duration
    # where a bound binds, from the solution before any slowing down (it relaxes every bound)
    fractions = rows.binding(nlp.values(solved, full, n)[:-1], bounds, nlp.split(solved, n)[0],
                             pdata.d1, pdata.ds, path.length)
    waypoint_times = traj.breaks[np.searchsorted(grid, path.knots)][path.index]
    scale = bounds.scale()
    diags = [
        Diagnostic("path", text="the toppra method's path: clamped cubic spline through the "
                   "distinct waypoints in chord-length s (rad; on a Cartesian request in the "
                   "knots' time-law times, s); only the timing differs, so a Cartesian "
                   "deviation measured for it carries over"),
        Diagnostic("grid_point_count", [n + 1], ""),
        Diagnostic("grid", grid.tolist(), "rad", "path parameter s of every grid point; "
                   "contains every knot"),
        Diagnostic("path_velocity", v.tolist(), "rad/s", "sd at every grid point"),
        Diagnostic("path_acceleration", a.tolist(), "rad/s^2", "sdd at every grid point"),
        Diagnostic("ipopt_iterations", [iterations], "", f"over {rounds} IPOPT solves (the "
                   "first from toppra's profile, each next from the previous solution); "
                   f"{reselections} of them after re-choosing the joints per point "
                   f"({k} in the end)"),
        Diagnostic("duration_over_toppra", [duration / toppra_duration], "",
                   f"toppra on the same grid and limits, without jerk limit: "
                   f"{toppra_duration:.6g} s"),
        Diagnostic("jerk_binding_fraction", [fractions[2]], "",
                   "fraction of the path length (grid intervals) where a jerk bound is active "
                   f"(within {rows.BINDING_RTOL:g} of it) at one of the interval's "
                   "constrained times"),
        Diagnostic("acceleration_binding_fraction", [fractions[1]], ""),
        Diagnostic("velocity_binding_fraction", [fractions[0]], ""),
        Diagnostic("final_time_scale", [time_scale], "", "the last solution slowed down in "
                   f"time by this factor to remove an excess instead of another solve (at most "
                   f"1 + {SCALE_COST:g} unless a note says why; 1 = not needed)"),
        Diagnostic("warm_start_slowdown", [slowdown], "", "time factor that made toppra's "
                   "profile jerk-feasible at the constrained points (IPOPT's start point)"),
        Diagnostic("limit_scale", [s.tolist() for s in scale], "",
                   "rows: velocity, acceleration, jerk; per joint the smallest factor a "
                   "constrained point's bound was multiplied by so that the trajectory stays "
                   "within the limits between them (1 = not tightened)"),
        Diagnostic("topp_jerk_solve_time", [solve_time], "s"),
    ]
    if a_ends != (0.0, 0.0):
        diags.append(Diagnostic("end_acceleration", list(a_ends), "rad/s^2", "with a non-zero "
                                "start / end velocity the path's curvature fixes the joint "
                                "acceleration's normal part q''_perp sd^2 there; the path "
                                "acceleration shown makes |q_ddot| smallest, it is not zero"))
    if remains:
        diags.append(Diagnostic("note", text=remains))
    if problem.times is not None:
        diags.append(Diagnostic("note", text="the requested waypoint times are not used: "
                                "topp_jerk gives the time-optimal timing of the path"))
    return Solution(traj, diags, waypoint_times=waypoint_times)


METHOD = Method(
    name="topp_jerk",
    description="Jerk-limited time-optimal timing of the toppra path (the clamped cubic spline "
    "through the waypoints) under joint velocity, acceleration and jerk limits, by CasADi/IPOPT "
    "from toppra's profile; exact degree-12 pieces.",
    source="textbook §6; TOPP3 (Pham & Pham 2017); casadi 3.8.2 / IPOPT",
    solve=solve,
    options=(
        *grid_options(max_error=2e-2, max_step=0.5),
        Option("joints_per_point", "", 3, "joints whose limits are rows of the problem at each "
               "grid point and interval (the nearest to their limits, re-chosen from all)"),
        Option("time_cap", "s", 2.0, "wall-time cap of each IPOPT solve"),
    ),
    reuses_knots_of="cubic_spline",
    on_request=True,  # an IPOPT solve per plan: run when asked for by name
)
