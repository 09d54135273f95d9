"""Ruckig segments as exact cubic pieces (textbook §6); used by
:mod:`solvers.optimal.ruckig_method`.

:func:`ruckig_segment` is one direct state-to-state Ruckig (community) solve;
:func:`exact_chain` turns consecutive segments into one trajectory of exact cubic pieces:
inside a Ruckig phase the jerk is constant, so each joint is a cubic; a segment's pieces are
the union of its joints' phase boundaries, each piece's cubic [p, v, a/2, j/6] integrated
from the joint's own phase start (Ruckig's arithmetic), every piece end checked against the
state there and each segment's end against Ruckig's ``at_time``.
"""

from __future__ import annotations

import threading

import numpy as np
import ruckig

from solvers.problem import Reason, SolverError
from solvers.trajectory import Trajectory

#: the brake phases' values when there are none (Ruckig's own are zeros then)
_NO_BRAKE = (0.0, 0.0)

#: pieces x joints up to which exact_chain evaluates the pieces' three states in one pass
_STACKED_CELLS = 4096


def ruckig_segment(p0, v0, p1, v1, vmax, amax, jmax,
                   synchronization=ruckig.Synchronization.Time, minimum_duration=None,
                   a0=None, a1=None):
    """One direct Ruckig solve. Returns (trajectory, result).

    ``minimum_duration`` (s): Ruckig's own option; the segment lasts at least that long.
    ``a0``, ``a1``: start / target accelerations (default 0).
    """
    dof = len(p0)
    otg, inp = _calculator(dof)
    inp.current_position = list(map(float, p0))
    inp.current_velocity = list(map(float, v0))
    inp.current_acceleration = [0.0] * dof if a0 is None else list(map(float, a0))
    inp.target_position = list(map(float, p1))
    inp.target_velocity = list(map(float, v1))
    inp.target_acceleration = [0.0] * dof if a1 is None else list(map(float, a1))
    inp.max_velocity = list(map(float, vmax))
    inp.max_acceleration = list(map(float, amax))
    inp.max_jerk = list(map(float, jmax))
    inp.synchronization = synchronization
    inp.minimum_duration = (float(minimum_duration) if minimum_duration is not None
                            and minimum_duration > 0.0 else None)
    out = ruckig.Trajectory(dof)
    result = otg.calculate(inp, out)
    return out, result


_CALCULATORS = threading.local()


def _calculator(dof: int) -> tuple[ruckig.Ruckig, ruckig.InputParameter]:
    """This thread's Ruckig calculator and input for ``dof`` joints, made once: an offline
    ``calculate`` reads nothing of an earlier call, and :func:`ruckig_segment` sets every
    input field it uses on each call (the others keep their defaults)."""
    made = getattr(_CALCULATORS, "by_dof", None)
    if made is None:
        made = _CALCULATORS.by_dof = {}
    if dof not in made:
        made[dof] = ruckig.Ruckig(dof), ruckig.InputParameter(dof)
    return made[dof]


def exact_trajectory(rtraj, dof: int) -> Trajectory:
    """The Ruckig trajectory as exact cubic pieces (see module doc)."""
    return exact_chain([rtraj], dof)


def _profile_arrays(rtrajs, dof: int):
    """Every segment's and joint's phases (2 brake + 7 profile + the final state held with
    zero jerk): durations (S, dof, 10), start states (S, dof, 10, 3), jerks (S, dof, 10)."""
    dur: list[float] = []
    pos: list[float] = []
    vel: list[float] = []
    acc: list[float] = []
    jerk: list[float] = []
    for rt in rtrajs:
        profiles = rt.profiles[0]  # one copy of the segment's profiles, not one per joint
        for d in range(dof):
            prof = profiles[d]
            if prof.accel.duration > 0.0:
                raise SolverError(Reason.NUMERICAL_ERROR, "unsupported Ruckig profile with a "
                                  "final acceleration phase")
            brake = prof.brake
            if brake.duration > 0.0:
                bt, bp, bv, ba, bj = brake.t, brake.p, brake.v, brake.a, brake.j
            else:  # no brake phase: Ruckig's brake arrays are all zeros then
                bt = bp = bv = ba = bj = _NO_BRAKE
            dur += bt
            dur += prof.t
            dur.append(0.0)
            for out, b, p, final in ((pos, bp, prof.p, prof.pf),
                                     (vel, bv, prof.v, prof.vf),
                                     (acc, ba, prof.a, prof.af)):
                out += b
                out += p[:7]
                out.append(final)
            jerk += bj
            jerk += prof.j
            jerk.append(0.0)
    s = len(rtrajs)
    shape = (s, dof, 10)
    return (np.array(dur, dtype=float).reshape(shape),
            np.stack([np.array(x, dtype=float).reshape(shape) for x in (pos, vel, acc)],
                     axis=3),
            np.array(jerk, dtype=float).reshape(shape))


def exact_chain(rtrajs, dof: int) -> Trajectory:
    """Ruckig segments one after the other as one trajectory of exact cubic pieces, all
    segments at once (the same pieces as concatenating :func:`exact_trajectory` of each).

    Per segment the pieces are the union of every joint's phase boundaries (closer than
    1e-12 of the segment merged); each piece's cubic is [p, v, a/2, j/6] from its start
    state, integrated from the joint's own phase start with the phase's jerk (Ruckig's own
    arithmetic). Every piece end is checked against the state there, and each segment's end
    against Ruckig's ``at_time``.
    """
    totals = np.array([float(rt.duration) for rt in rtrajs])
    dur, state, jerk = _profile_arrays(rtrajs, dof)
    starts = np.concatenate([np.zeros(dur.shape[:2] + (1,)), np.cumsum(dur, axis=2)],
                            axis=2)[:, :, :10]  # (S, dof, 10); the final state at the sum
    nseg = len(rtrajs)
    tol = 1e-12 * np.maximum(1.0, totals)
    # candidate breaks per segment: 0, every phase end, the total; sorted, merged
    cand = np.concatenate([np.zeros((nseg, 1)), np.cumsum(dur, axis=2).reshape(nseg, -1),
                           totals[:, None]], axis=1)
    cand = np.sort(np.minimum(np.maximum(cand, 0.0), totals[:, None]), axis=1)
    keep = np.concatenate([np.ones((nseg, 1), bool), np.diff(cand, axis=1) > tol[:, None]],
                          axis=1)
    seg = np.broadcast_to(np.arange(nseg)[:, None], cand.shape)[keep]
    local = cand[keep]
    last = np.flatnonzero(np.append(seg[1:] != seg[:-1], True))  # each segment's last break
    local[last] = totals[seg[last]]
    # pieces: consecutive breaks of one segment; a zero-length segment is one hold piece
    starts_i = np.setdiff1d(np.arange(len(local)), last)
    zero = totals <= 0.0
    piece_seg = np.concatenate([seg[starts_i], np.flatnonzero(zero)])
    piece_t0 = np.concatenate([local[starts_i], np.zeros(int(zero.sum()))])
    piece_t1 = np.concatenate([local[starts_i + 1], np.zeros(int(zero.sum()))])
    order = np.lexsort((piece_t0, piece_seg))
    piece_seg, piece_t0, piece_t1 = piece_seg[order], piece_t0[order], piece_t1[order]

    st = starts[piece_seg]  # (m, dof, 10): phase start times
    flat_state, flat_jerk = state.reshape(-1, 3), jerk.reshape(-1)
    row = (piece_seg[:, None] * dof + np.arange(dof)) * 10  # (m, dof): phase 0 of each

    def at(t: np.ndarray, st: np.ndarray, row: np.ndarray):
        """Position, velocity, acceleration and jerk (each (rows, dof)) at the local times
        t of the pieces whose phase starts and first phase index are st, row."""
        k = np.full(t.shape + (dof,), -1)  # the last phase starting by t
        for phase in range(10):
            k += st[:, :, phase] <= t[:, None]
        k = np.clip(k, 0, 9)
        dt = np.maximum(t[:, None] - np.take_along_axis(st, k[..., None], axis=2)[..., 0],
                        0.0)
        x0 = flat_state[row + k]  # (rows, dof, 3)
        j = flat_jerk[row + k]
        p = x0[..., 0] + dt * (x0[..., 1] + dt * (x0[..., 2] / 2.0 + dt * j / 6.0))
        v = x0[..., 1] + dt * (x0[..., 2] + dt * j / 2.0)
        return p, v, x0[..., 2] + dt * j, j

    m = len(piece_t0)
    times = (piece_t0, 0.5 * (piece_t0 + piece_t1), piece_t1)  # start, middle, end
    if m * dof <= _STACKED_CELLS:  # one pass over 3m rows (fewer numpy calls)
        p, v, acc, j = at(np.concatenate(times), np.tile(st, (3, 1, 1)), np.tile(row, (3, 1)))
        p0, v0, a0, jm, p1 = p[:m], v[:m], acc[:m], j[m:2 * m], p[2 * m:]
    else:  # three passes over m rows (temporaries that stay in cache)
        (p0, v0, a0, _), (_, _, _, jm), (p1, _, _, _) = [at(t, st, row) for t in times]
    h = (piece_t1 - piece_t0)[:, None]
    jk = np.where(h > 0.0, jm, 0.0)  # the phase's jerk, from the piece's middle
    poly = np.stack([p0, v0, 0.5 * a0, jk / 6.0], axis=1)  # from its start
    offsets = np.concatenate([[0.0], np.cumsum(totals)])
    breaks = np.append(offsets[piece_seg] + piece_t0, offsets[-1])
    end_p = poly[:, 0] + h * (poly[:, 1] + h * (poly[:, 2] + h * poly[:, 3]))
    want = p1  # the position at each piece's end
    ruckig_end = np.array([rt.at_time(float(T))[0] for rt, T in zip(rtrajs, totals,
                                                                       strict=True)])
    seg_last = np.append(piece_seg[1:] != piece_seg[:-1], True)
    err = max(float(np.max(np.abs(end_p - want))),
              float(np.max(np.abs(want[seg_last] - ruckig_end[piece_seg[seg_last]]))))
    scale = max(1.0, float(np.max(np.abs(want))))
    if err > 1e-8 * scale:
        raise SolverError(Reason.NUMERICAL_ERROR, "the cubic pieces built from the Ruckig "
                          f"profile do not match its evaluation (error {err:.3g})")
    return Trajectory(breaks, poly)
