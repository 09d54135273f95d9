"""Time-optimal path parametrisation with TOPPRA (textbook §6), as a Plan method.

Path: the clamped chord-length cubic spline through the waypoints (:mod:`solvers.optimal.path`;
on a Cartesian request the spline in the knots' time-law times, the C2 spline method's curve).
TOPPRA (package ``toppra``, Pham & Pham 2018) finds the fastest s(t) along it under the joint
velocity limits |q'(s) sd| <= V and acceleration limits |q'(s) sdd + q''(s) sd^2| <= A
(toppra's "interpolation" discretisation: imposed at both ends of every grid interval), with
sd(0), sd(L) realising the requested start / end velocities.

Output, exact: with a constant path acceleration u_i on each grid interval (toppra's
``ParametrizeConstAccel``), s(tau) = s_i + sd_i tau + u_i tau^2 / 2 and, the grid containing
every spline knot, q(s(tau)) is a cubic composed with a quadratic: a degree-6 polynomial in
time per grid interval, stored as such in the :class:`~solvers.trajectory.Trajectory`.

The limits are imposed at the grid points only; between them the realised velocity and
acceleration can exceed them slightly. The result's exact extrema on every grid interval are
therefore computed (the joint acceleration is a quadratic in s there, see :func:`interval_peaks`)
and TOPPRA is re-run with the offending joint's limit tightened by the ratio (reported as
``limit_scale``); where two such rounds do not suffice (the excess sits where another
constraint binds at the next grid point, so tightening converges slowly), the grid intervals
still exceeding a limit by more than ``REFINE_ABOVE`` are split in two (the excess shrinks
about 4x per split; not done when the grid point count was requested). The returned
trajectory is within the limits it was given, never clipped; the final grid is reported.
The solve, the composition, the interval peaks and the remedies are in
:mod:`solvers.optimal.toppra_timing`; this module is the method around them.

The geometric path is the spline itself, whatever the timing: a Cartesian deviation measured
for this path carries over unchanged (only the timing differs).

Grid (:func:`solvers.optimal.path.make_grid`): every knot, uniform cuts per knot interval
bounding toppra's error estimate, denser at ends at rest; option ``grid_points`` fixes the
count. Reported: the grid, sd at every grid point, the limit scales and the solver attempts,
so a direct toppra call reproduces the result. On request (option ``certificate`` = 1), the
CasADi certificate (:mod:`solvers.optimal.certificate`: the same discrete problem solved
independently, ``certificate_duration`` and ``toppra_to_certificate_ratio``) on the final
grid, whatever its size, within what the deadline leaves (or a note saying why it did not
run or finish). The duration on the grid split in two (``doubled_grid_duration``, the order
of what the discretisation costs) is solved only where the exact peaks cannot show that the
limits hold between grid points (the remedies stopped short), or on request.

Failures: the remedies tried in order are the proposed grid, then a grid twice and four times
as dense (toppra #226 / #14 / #16 / #183). Only the ``seidel`` solver wrapper is used:
toppra 0.6.10 switches its ECOS wrapper off in its own source ("ecos solver is currently
failing"), qpOASES has no package on the index, and the cvxpy wrapper (tried with cvxpy
1.9.3) returned no solution on a 6-DOF problem that seidel solves, so "another wrapper" is
not a remedy here; the failure message says so.
Then ``SolverError(Reason.INFEASIBLE)`` says at which grid point and which joint limits bind.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Mapping

import numpy as np

from solvers.method import Method, Option
from solvers.optimal.certificate import constant_accel_duration, solve_certificate
from solvers.optimal.path import (
    MAX_AUTO_GRID_POINTS,
    SplinePath,
    build_path,
    check_end_velocities,
    grid_options,
    make_grid,
    path_parameter,
    validate_limits,
)
from solvers.optimal.toppra_timing import (  # noqa: F401  (re-exported for direct callers)
    Timed,
    compose,
    interval_peaks,
    peaks,
    refine,
    run_toppra,
    solve_toppra,
    time_path,
    toppra_path,
)
from solvers.problem import Diagnostic, MotionType, Problem, Reason, Solution, SolverError
from solvers.trajectory import hold

#: the certificate is not started when the deadline leaves less than this (s); IPOPT gets
#: CERTIFICATE_SHARE of what is left, so the Plan can still answer
CERTIFICATE_MIN_TIME = 0.05
CERTIFICATE_SHARE = 0.8


#: the last few paths and initial grids, by their inputs: within one Plan, ruckig re-times
#: the very path toppra just timed and measures its deviation from it
_PREPARED: OrderedDict[bytes, tuple[SplinePath, np.ndarray | None]] = OrderedDict()
_PREPARED_SIZE = 4
_PREPARED_LOCK = threading.Lock()


def prepared(positions: np.ndarray, start_velocity: np.ndarray, end_velocity: np.ndarray,
             options: Mapping[str, float] | None = None,
             parameter: np.ndarray | None = None) -> tuple[SplinePath, np.ndarray | None]:
    """The spline path through ``positions`` (:func:`~solvers.optimal.path.build_path`) and
    its initial grid (:func:`~solvers.optimal.path.make_grid` with the grid ``options``, the
    defaults where absent; None for a zero-length path), remembered for the last few inputs.
    Raises what they raise."""
    options = options or {}
    grid_args = (float(options.get("max_error", 5e-3)), float(options.get("max_step", 0.2)),
                 float(int(options.get("min_grid_points", 100))),
                 float(int(options.get("grid_points", 0))))
    parts = [np.asarray(positions, dtype=float), np.asarray(start_velocity, dtype=float),
             np.asarray(end_velocity, dtype=float), np.array(grid_args),
             np.zeros(0) if parameter is None else np.asarray(parameter, dtype=float)]
    key = repr([p.shape for p in parts]).encode() + b"".join(
        np.ascontiguousarray(p).tobytes() for p in parts)
    with _PREPARED_LOCK:
        hit = _PREPARED.get(key)
        if hit is not None:
            _PREPARED.move_to_end(key)
            return hit
    path = build_path(positions, start_velocity, end_velocity, parameter)
    grid = None if path.spline is None else make_grid(
        path, max_error=grid_args[0], max_step=grid_args[1], min_points=int(grid_args[2]),
        points=int(grid_args[3]))
    if grid is not None:
        grid.flags.writeable = False  # shared by every caller of the remembered entry
    with _PREPARED_LOCK:
        _PREPARED[key] = path, grid
        while len(_PREPARED) > _PREPARED_SIZE:
            _PREPARED.popitem(last=False)
    return path, grid


def timing(problem: Problem, options: Mapping[str, float] | None = None
           ) -> tuple[SplinePath, np.ndarray | None, Timed | None]:
    """TOPPRA's timing of the problem's path (after the limit remedies), without the
    method's diagnostics: ``(path, initial grid, timed)``, the last two None for a
    zero-length path. ``options``: the grid options (defaults where absent). Raises
    SolverError like :func:`solve`."""
    lim = problem.limits
    validate_limits(lim)
    vmax = np.asarray(lim.max_velocity, dtype=float)
    amax = np.asarray(lim.max_acceleration, dtype=float)
    check_end_velocities(problem.start_velocity, problem.end_velocity, vmax)
    path, grid = prepared(problem.positions, problem.start_velocity, problem.end_velocity,
                          options, path_parameter(problem))
    if grid is None:
        return path, None, None
    return path, grid, time_path(problem, path, grid, vmax, amax)


def solve(problem: Problem) -> Solution:
    if problem.motion != MotionType.COORDINATED:
        raise SolverError(Reason.NOT_APPLICABLE, "TOPPRA times one geometric path for all joints "
                          "together: it applies to coordinated motion only", not_applicable=True)
    vmax = np.asarray(problem.limits.max_velocity, dtype=float)
    amax = np.asarray(problem.limits.max_acceleration, dtype=float)
    path, grid, timed = timing(problem, problem.options)
    notes = _notes(problem)
    if timed is None:
        return Solution(hold(path.points[0], 0.0),
                        [Diagnostic("path", text="zero-length path: a zero-duration hold")
                         ] + notes, waypoint_times=np.zeros(len(problem.positions)))
    if int(problem.option("grid_points", 0)) == 0 and len(grid) >= MAX_AUTO_GRID_POINTS:
        notes.append(Diagnostic("note", text=f"the automatic grid stopped at its grid cap of "
                                f"{MAX_AUTO_GRID_POINTS} points: the discretisation error "
                                "bound (max_error) is not met on this long path"))
    tpath, grid, sd, traj = timed.tpath, timed.grid, timed.sd, timed.traj
    v_used, a_used, initial = timed.v_used, timed.a_used, timed.initial
    first_duration, toppra_time = timed.first_duration, timed.toppra_time
    attempts, tighten_note = list(timed.attempts), timed.tighten_note
    times = traj.breaks
    at_knot = np.searchsorted(grid, path.knots)
    waypoint_times = times[at_knot][path.index]
    duration = constant_accel_duration(grid, sd**2)
    cartesian = problem.knots is not None
    unit = "s" if cartesian else "rad"
    diags = [
        Diagnostic("path", text="clamped cubic spline through the distinct waypoints in "
                   + ("the knots' times on the requested time law (s), the C2 spline "
                      "method's curve through the same knots; end tangents the requested "
                      "end velocities" if cartesian else
                      "chord-length s (rad); end tangents 0, or the requested end "
                      "velocity's direction")
                   + "; the geometric path does not depend on the timing, so a "
                   "Cartesian deviation measured for it carries over"),
        Diagnostic("path_knots", path.knots.tolist(), unit),
        Diagnostic("grid_point_count", [len(grid)], ""),
        Diagnostic("grid", grid.tolist(), unit, "path parameter s of every grid point; "
                   "contains every knot"),
        Diagnostic("path_velocity", sd.tolist(), unit + "/s", "sd at every grid point"),
        Diagnostic("sd_start_end", [path.sd_start, path.sd_end], unit + "/s"),
        Diagnostic("solver", text="toppra 0.6.10 TOPPRA, seidel wrapper, interpolation "
                   "discretisation, ParametrizeConstAccel; attempts: " + "; ".join(attempts)),
        Diagnostic("limit_scale", np.stack([v_used / vmax, a_used / amax]).tolist(), "",
                   "rows: velocity, acceleration; the factors the limits were multiplied by "
                   "in the final toppra call so that the trajectory stays within the given "
                   "limits between grid points (1 = not tightened)"),
        Diagnostic("jerk", text="TOPPRA has no jerk limit (toppra #133): the path "
                   "acceleration is constant per grid interval, so the joint acceleration jumps "
                   "at the grid points (C1); a finite max_jerk is reported as exceeded"),
        Diagnostic("toppra_duration", [duration], "s"),
        Diagnostic("untightened_duration", [first_duration], "s",
                   "toppra's duration with the given limits on the initial grid, before the "
                   "remedies (it exceeds them slightly between grid points); the gap is the "
                   "cost of staying within them"),
        Diagnostic("toppra_solve_time", [toppra_time], "s"),
    ]
    if tighten_note:
        diags.append(Diagnostic("note", text=tighten_note))
    holds = bool(np.all(timed.peak_velocity <= vmax) and np.all(timed.peak_acceleration <= amax))
    diags += _doubling_check(problem, tpath, initial, vmax, amax, path, first_duration, holds)
    diags += _certificate(problem, path, grid, v_used, a_used, duration)
    return Solution(traj, diags + notes, waypoint_times=waypoint_times)


def _mode(problem: Problem, name: str, default: int, allowed: tuple[int, ...]) -> int:
    value = problem.option(name, default)
    if value not in allowed:
        raise SolverError(Reason.INVALID_OPTION,
                          f"{name} must be one of {list(allowed)}, got {value}")
    return int(value)


def _certificate(problem: Problem, path: SplinePath, grid: np.ndarray, vmax: np.ndarray,
                 amax: np.ndarray, duration: float) -> list[Diagnostic]:
    """The CasADi certificate on the final grid when asked for (any grid size), within the
    deadline: IPOPT gets CERTIFICATE_SHARE of the time left; not started below
    CERTIFICATE_MIN_TIME (the note says so)."""
    if _mode(problem, "certificate", 0, (0, 1, 2)) == 0:
        return []
    problem.deadline.check()
    left = problem.deadline.remaining()
    if left is not None and left < CERTIFICATE_MIN_TIME:
        return [Diagnostic("certificate", text=f"not run: the deadline leaves {left:.3g} s, "
                           f"less than the {CERTIFICATE_MIN_TIME} s the certificate needs at "
                           f"least ({len(grid)} grid points)")]
    cert = solve_certificate(path, grid, vmax, amax, path.sd_start, path.sd_end,
                             max_wall_time=None if left is None else CERTIFICATE_SHARE * left)
    text = (f"CasADi/IPOPT on the same path, grid ({len(grid)} points) and limits as the final "
            f"toppra call (limit_scale times the given ones); status {cert.status}, max "
            f"relative constraint violation {cert.max_violation:.2e}")
    if cert.status == "Maximum_WallTime_Exceeded":
        text += "; stopped at the deadline's share, so not a certificate"
    out = [Diagnostic("certificate_duration", [cert.duration], "s", text),
           Diagnostic("certificate_solve_time", [cert.solve_time], "s")]
    if cert.success and cert.duration > 0:
        out.append(Diagnostic("toppra_to_certificate_ratio", [duration / cert.duration], ""))
    return out


def _doubling_check(problem: Problem, tpath, grid: np.ndarray, vmax: np.ndarray,
                    amax: np.ndarray, path: SplinePath, first_duration: float,
                    holds: bool) -> list[Diagnostic]:
    """The untightened duration on the grid split in two: what a denser grid would gain.
    Mode 1 solves it only where the exact peaks do not show the limits hold (``holds``)."""
    mode = _mode(problem, "doubling_check", 1, (0, 1, 2))
    if mode == 0 or (mode == 1 and (holds or problem.cartesian is not None)):
        return []
    problem.deadline.check()
    fine = refine(grid, 2)
    sd, _ = solve_toppra(tpath, fine, vmax, amax, path.sd_start, path.sd_end)
    if sd is None:
        return [Diagnostic("doubled_grid_duration", text="toppra failed on the doubled grid")]
    doubled = constant_accel_duration(fine, sd**2)
    return [Diagnostic("doubled_grid_duration", [doubled], "s",
                       f"toppra with the given limits on the initial grid split in two "
                       f"({len(fine)} points); the untightened duration on the initial grid "
                       f"is {first_duration / doubled - 1.0:.3%} longer: the order of what "
                       "the discretisation costs (denser grids gain less each time)")]


def _notes(problem: Problem) -> list[Diagnostic]:
    out = []
    if problem.times is not None:
        out.append(Diagnostic("note", text="the requested waypoint times are not used: TOPPRA "
                              "gives the time-optimal timing of the path"))
    if problem.velocities is not None and len(problem.velocities) > 2 \
            and np.any(problem.velocities[1:-1]):
        out.append(Diagnostic("note", text="interior pass-through velocities are not used: "
                              "the path's tangent and the optimal timing fix them"))
    return out


METHOD = Method(
    name="toppra",
    description="Time-optimal timing (TOPPRA) of the clamped cubic spline path through the "
    "waypoints under joint velocity and acceleration limits; exact degree-6 pieces.",
    source="textbook §6; toppra 0.6.10 (Pham & Pham 2018); certificate by CasADi/IPOPT",
    solve=solve,
    options=(
        *grid_options(max_error=5e-3, max_step=0.2),
        Option("doubling_check", "", 1, "1 = also solve on the doubled grid and report the "
               "duration there (the discretisation effect) when the exact peaks do not show "
               "the limits hold between grid points (not in Cartesian knot searches), "
               "2 = always, 0 = off"),
        Option("certificate", "", 0, "1 = also solve the minimum-time problem on the final "
               "grid with CasADi/IPOPT (any grid size, within the deadline; in a Cartesian "
               "request every knot-search solve runs it) and report its duration and "
               "toppra's ratio to it; 0 = off"),
    ),
    reuses_knots_of="cubic_spline",
)
