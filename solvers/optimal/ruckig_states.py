"""The states a Ruckig chain passes the waypoints in (textbook §6): the velocities and
accelerations :mod:`solvers.optimal.ruckig_method` gives each segment's end.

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
"""

from __future__ import annotations

import numpy as np

from solvers import timing
from solvers.interpolants.cubic_heuristic import heuristic_velocities as sign_rule_velocities
from solvers.interpolants.cubic_spline import spline_velocities
from solvers.problem import MotionType, Problem, Reason, SolverError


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


def toppra_states(problem: Problem):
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


def pass_through_states(problem: Problem, points: np.ndarray, keep: np.ndarray,
                        t_given: np.ndarray | None
                        ) -> tuple[np.ndarray, np.ndarray | None, str, str]:
    """The pass-through velocities and accelerations at the distinct waypoints ``points``
    (``keep``: their indices among the problem's; ``t_given``: their requested times, or
    None when the chain does not use them), by the ``pass_through`` and
    ``pass_through_acceleration`` options (see the module doc). Returns ``(velocities (m,
    dof), accelerations (m, dof) or None for zeros, the velocity rule, the acceleration
    rule)``: the velocities times ``velocity_scale``, clipped to the limits, the problem's
    start and end velocities at the ends, all zero unless the motion is coordinated. Raises
    SolverError when a given pass-through velocity exceeds its limit."""
    lim = problem.limits
    vmax, amax, jmax = lim.max_velocity, lim.max_acceleration, lim.max_jerk
    m = len(points)
    moving = problem.motion == MotionType.COORDINATED
    rule = int(problem.option("pass_through", 0))
    acc_toppra = spline = None  # spline: the C2 spline's (velocities, accelerations)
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
            states = toppra_states(problem)
            if states is not None:
                (base, acc_toppra), rule_text = states, "TOPPRA's velocity at each waypoint"
            else:
                base, rule_text = heuristic_velocities(problem, points), \
                    "heuristic velocities (TOPPRA failed)"
        elif rule == 0 and np.all(np.diff(t_given) > 0):
            spline = spline_states(points, t_given, problem.start_velocity,
                                   problem.end_velocity)
            base = spline[0]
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
            if spline is None:
                spline = spline_states(points, t_given, problem.start_velocity,
                                       problem.end_velocity)
            acc_base = valid_accelerations(spline[1], base, vmax, amax, jmax)
            acc_text = ("accelerations of the C2 spline through the waypoints at the "
                        "requested times, made valid")
    return base, acc_base, rule_text, acc_text
