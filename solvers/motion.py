"""Motion types of lecture §2 for the rest-to-rest (point-to-point) interpolants.

A path through n waypoints is n - 1 point-to-point moves; the robot is at rest at every
waypoint (all joints arrive before the next move starts). Within a move every joint follows
a one-joint rest-to-rest *profile* (linear eq. 8, trapezoid eq. 13, cycloid eq. 16) in its
own time *slot*:

- ``axis_by_axis``: one joint moves at a time, in joint order, each at its own limits; the
  move lasts the sum of the joints' solo times (durations add up);
- ``simultaneous``: all joints start together, each at its own limits, each ending at its own
  time (its solo profile), then holding; the move lasts as long as the slowest joint;
- ``coordinated`` (isochronous): all joints start and end together; every joint's profile is
  stretched to the slowest joint's time, each within its own limits.

With caller-given waypoint times the move lasts the given time: coordinated stretches every
joint to it; simultaneous and axis-by-axis keep the solo slots (and hold until the given
time). If a given time is shorter than a joint needs, that joint's slot is squeezed and its
limits are exceeded: reported (diagnostic ``limits_not_met``) and caught by the central check,
never hidden.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from solvers.interpolants._knots import check_times, matrix
from solvers.method import Option
from solvers.problem import Diagnostic, Limits, MotionType, Problem, Reason, SolverError
from solvers.trajectory import Trajectory, hold, stack_pieces

#: (distance (m,), slot duration (m,), V, a) -> (lengths (m, P), poly (m, P, k), harmonic
#: (m, P, 3) or None); the polynomials are relative to the start position of the move
PieceBuilder = Callable[[np.ndarray, np.ndarray, float, float],
                        tuple[np.ndarray, np.ndarray, np.ndarray | None]]


#: (distance, V, a, J) -> the profile's minimum rest-to-rest time, elementwise, s
ProfileTime = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Profile:
    """A one-joint rest-to-rest profile: its minimum time and its pieces for a given time.
    Each lives with its interpolant (eq. 8 linear, eq. 13 trapezoid, eq. 16 sinusoidal)."""

    name: str
    pieces: PieceBuilder
    time: ProfileTime


@dataclass
class Slots:
    """Per move i and joint j: when joint j moves within move i. Times in s."""

    move_durations: np.ndarray  # (m,)
    solo: np.ndarray  # (m, dof) each joint's minimum time at its own limits
    start: np.ndarray  # (m, dof) slot start, from the start of the move
    duration: np.ndarray  # (m, dof) slot length


def plan_slots(solo: np.ndarray, motion: MotionType, given: np.ndarray | None) -> Slots:
    """Slots of every joint in every move for a motion type (see the module docstring).

    Parameters
    ----------
    solo : ndarray (m, dof), each joint's solo (minimum) time per move, s
    motion : MotionType
    given : ndarray (m,) of caller-given move durations (s), or None to derive them
    """
    m, dof = solo.shape
    if motion == MotionType.AXIS_BY_AXIS:
        total = solo.sum(axis=1)
        moves = total if given is None else given
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # not selected
            squeeze = np.where(total > moves, moves / np.where(total > 0, total, 1.0), 1.0)
        duration = solo * squeeze[:, None]
        start = np.cumsum(duration, axis=1) - duration
    else:
        moves = (solo.max(axis=1) if dof else np.zeros(m)) if given is None else given
        if motion == MotionType.SIMULTANEOUS:
            duration = np.minimum(solo, moves[:, None])
        else:
            duration = np.broadcast_to(moves[:, None], solo.shape).copy()
        start = np.zeros_like(solo)
    return Slots(np.asarray(moves, dtype=float), solo, start, duration)


def rest_to_rest(problem: Problem, profile: Profile, refuse_velocities: bool = True
                 ) -> tuple[Trajectory, np.ndarray, list[Diagnostic], Slots | None]:
    """Point-to-point moves through every waypoint under ``problem.motion``.

    ``refuse_velocities``: raise NOT_APPLICABLE when the problem gives non-zero pass-through
    velocities (they cannot be honoured at rest). Returns ``(trajectory, waypoint_times,
    diagnostics, slots)``; the trajectory is at rest at every waypoint at its waypoint time.
    """
    q = np.asarray(problem.positions, dtype=float)
    n, dof = q.shape
    if n == 1:
        return hold(q[0]), np.zeros(1), [], None
    given_v = problem.velocities
    if refuse_velocities and given_v is not None and np.any(np.asarray(given_v) != 0.0):
        raise SolverError(Reason.NOT_APPLICABLE, f"{profile.name} moves rest to rest through every "
                          "waypoint; it cannot honour the given non-zero velocities",
                          not_applicable=True)
    lim = problem.limits
    solo = profile.time(np.diff(q, axis=0), lim.max_velocity[None, :],
                        lim.max_acceleration[None, :], lim.max_jerk[None, :])
    given = None
    if problem.times is not None:
        times = np.asarray(problem.times, dtype=float)
        check_times(problem, times)
        given = np.diff(times)
    slots = plan_slots(solo, problem.motion, given)
    move_start = np.concatenate([[0.0], np.cumsum(slots.move_durations)])
    total = float(move_start[-1])
    if total <= 1e-12:  # nothing (or only a sub-picosecond sliver) to move: hold
        if given is not None and np.any(q != q[0]):
            raise SolverError(Reason.INVALID_TIMES,
                              f"the given times span {total:.3g} s, too short "
                              "to move between different waypoints")
        return hold(q[-1]), move_start, [], slots
    problem.deadline.check()
    b, p, h = _joint_pieces(q, move_start, slots.start, slots.duration, profile,
                            lim.max_velocity, lim.max_acceleration)
    traj = stack_pieces(list(b), list(p), None if h is None else list(h))
    diags = [
        Diagnostic("waypoint_times", move_start, "s",
                   "time of arrival at each waypoint"
                   + (" (at rest)" if profile.name != "linear" else "") + ", "
                   + ("given" if given is not None else
                      f"derived from the limits ({problem.motion.value})")),
        Diagnostic("segment_times", slots.move_durations, "s", "duration of each move"),
        matrix("joint_solo_times", solo, "s",
               "each joint's minimum time per move at its own limits (move x joint)"),
        matrix("joint_move_times", slots.duration, "s",
               "time each joint actually moves per move (move x joint)"),
    ]
    short = slots.duration < solo * (1.0 - 1e-9) - 1e-15
    if np.any(short):
        rows = np.argwhere(short)
        names = list(problem.joint_names) + [str(j) for j in range(len(problem.joint_names), dof)]
        detail = "; ".join(f"move {i} joint {names[j]}: needs {solo[i, j]:.6g} s, "
                           f"has {slots.duration[i, j]:.6g} s" for i, j in rows[:10])
        diags.append(Diagnostic(
            "limits_not_met",
            np.column_stack([rows, solo[short], slots.duration[short]]), "",
            f"given times too short for the limits in {len(rows)} (move, joint) slot(s) "
            f"[columns: move, joint, needed s, given s]: {detail}"))
    return traj, move_start, diags, slots


def scaled_limits(problem: Problem) -> Limits:
    """The joint limits lowered by the options ``velocity_fraction`` and
    ``acceleration_fraction`` (see :func:`fraction_options`), each in (0, 1]."""
    fv = problem.option("velocity_fraction", 1.0)
    fa = problem.option("acceleration_fraction", 1.0)
    for name, f in (("velocity_fraction", fv), ("acceleration_fraction", fa)):
        if not (0.0 < f <= 1.0):
            raise SolverError(Reason.INVALID_OPTION, f"{name} must be in (0, 1], got {f}")
    lim = problem.limits
    return Limits(lim.max_velocity * fv, lim.max_acceleration * fa, lim.max_jerk)


def fraction_options(speed: str, acceleration: str) -> tuple[Option, Option]:
    """The two options read by :func:`scaled_limits`; ``speed`` / ``acceleration`` name what
    the fraction applies to in the method's profile."""
    return (Option("velocity_fraction", "", 1.0, f"{speed} as a fraction of the velocity "
                   "limit, in (0, 1]"),
            Option("acceleration_fraction", "", 1.0, f"{acceleration} as a fraction of the "
                   "acceleration limit, in (0, 1]"))


def _joint_pieces(q: np.ndarray, move_start: np.ndarray, slot_start: np.ndarray,
                  slot_dur: np.ndarray, profile: Profile, v_max: np.ndarray,
                  a_max: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Breaks, coefficients and harmonics of every joint over all moves (hold, move, hold),
    all joints at once: q (n, dof), slots (m, dof), limits (dof,). Returns breaks
    (dof, L + 1), coefficients (dof, L, k) and harmonics (dof, L, 3) or None, one row per
    joint (the profile sees every joint's moves one after the other, each with its joint's
    limits)."""
    m, dof = slot_dur.shape
    d = np.diff(q, axis=0).T.ravel()  # (dof * m,), joint by joint
    lengths, poly, harm = profile.pieces(d, slot_dur.T.ravel(), np.repeat(v_max, m),
                                         np.repeat(a_max, m))
    k = poly.shape[2]
    pieces = lengths.shape[1]
    poly = poly.reshape(dof, m, pieces, k).copy()
    poly[:, :, :, 0] += q[:-1].T[:, :, None]
    before = np.zeros((dof, m, 1, k))
    before[:, :, 0, 0] = q[:-1].T
    after = np.zeros((dof, m, 1, k))
    after[:, :, 0, 0] = q[1:].T
    move_len = np.diff(move_start)
    tail = np.maximum(move_len - slot_start.T - slot_dur.T, 0.0)  # (dof, m)
    all_len = np.concatenate([slot_start.T[:, :, None], lengths.reshape(dof, m, pieces),
                              tail[:, :, None]], axis=2)
    all_poly = np.concatenate([before, poly, after], axis=2)
    offsets = move_start[:-1, None] + np.concatenate(
        [np.zeros((dof, m, 1)), np.cumsum(all_len, axis=2)], axis=2)
    offsets = np.minimum(offsets, move_start[1:, None])
    offsets[:, :, -1] = move_start[1:]
    b = np.concatenate([offsets[:, :, :-1].reshape(dof, -1),
                        np.full((dof, 1), move_start[-1])], axis=1)
    b = np.maximum.accumulate(b, axis=1)
    p = all_poly.reshape(dof, -1, k)
    h = None
    if harm is not None:
        zero = np.zeros((dof, m, 1, 3))
        h = np.concatenate([zero, harm.reshape(dof, m, pieces, 3), zero],
                           axis=2).reshape(dof, -1, 3)
    return b, p, h
