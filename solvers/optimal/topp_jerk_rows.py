"""The inequality rows of ``topp_jerk``'s problem (:data:`topp_jerk_nlp.GROUPS`): their
bounds, the joints each grid point and interval carries, and what their exact values say.

Every group of rows is one kind of limit (velocity, acceleration, jerk) at one kind of place:
the grid points, the start, end or an inner time of every interval, or inside the end
intervals. Its values for every joint at a solution are :func:`topp_jerk_nlp.values`. Each row
has its own bound, the joint's limit at first, lowered locally where the trajectory exceeds
the limit between the constrained times (:meth:`Bounds.tighten`). The velocity at the grid
points is a bound on sd for every joint (``Bounds.v``), not a row.
"""

from __future__ import annotations

import numpy as np

from solvers.optimal import topp_jerk_nlp as nlp

#: intervals whose peak is within NEAR (relative) of a limit have that bound lowered by their
#: overshoot too, so that the next solve does not push them over
NEAR = 1e-2
#: the overshoot is applied to this power (the peak moves when the bound does)
OVERCORRECT = 1.0
#: a constraint is binding when within this fraction of its bound
BINDING_RTOL = 1e-3
_ENDS = len(nlp.GROUPS) - 1  # the group inside the end intervals, last
_TAUS = len(nlp.END_ROW_TAUS)


class Bounds:
    """Per constrained time and joint, the bound imposed (tightened locally between solves):
    ``v`` the velocity at the grid points (N + 1, dof), ``rows`` one array per group, shaped
    like its values for every joint; the rows inside an end interval are unbounded at an end
    that moves (they are for the zero tangent of an end at rest)."""

    def __init__(self, n: int, limits, at_rest=(True, True)) -> None:
        self.limits = limits
        self.ends = nlp.end_intervals(n)
        self.v = np.tile(limits[nlp.VELOCITY], (n + 1, 1))
        counts = {"point": n + 1, "ends": len(self.ends) * _TAUS}
        self.rows = [np.tile(limits[g.kind], (counts.get(g.where, n), 1)) for g in nlp.GROUPS]
        side = np.repeat(self.ends >= (n + 1) // 2, _TAUS).astype(int)
        self.free = ~np.asarray(at_rest)[side]
        self.rows[_ENDS][self.free] = np.inf

    def nlp(self, n: int, d1: np.ndarray, ends, pt: np.ndarray, iv: np.ndarray):
        """lbx, ubx, lbg, ubg for the joints ``pt`` (grid points) and ``iv`` (intervals)."""
        with np.errstate(divide="ignore"):
            vcap = np.min(self.v / np.abs(d1), axis=1)  # every joint, as bounds on sd
        inf = np.full(n + 1, np.inf)
        lbx = np.concatenate([np.zeros(n + 1), -inf, np.full(n, nlp.MIN_STEP_TIME)])
        ubx = np.concatenate([vcap, inf, np.full(n, np.inf)])
        (v0, v1), (a0, a1) = ends
        for k, ve, ae in ((0, v0, a0), (n, v1, a1)):
            lbx[k] = ubx[k] = ve
            lbx[n + 1 + k] = ubx[n + 1 + k] = ae
        caps = [(r if g.where == "ends" else
                 np.take_along_axis(r, pt if g.where == "point" else iv, axis=1)).ravel("F")
                for g, r in zip(nlp.GROUPS, self.rows, strict=True)]
        hi = np.concatenate(caps + [np.zeros(n)])
        return lbx, ubx, -hi, hi

    def tighten(self, peaks, tops, margin: float) -> None:
        """Lower the bounds of every interval and joint whose peak is within NEAR of its
        limit, to limit / overshoot (times 1 - 2 margin), the overshoot being the peak over the
        largest value at the interval's constrained times. ``peaks``, ``tops``: velocity,
        acceleration, jerk, each (N, dof), absolute. A grid point takes the lower of its two
        intervals' targets."""
        factor = 1.0 - 2.0 * margin
        targets = []
        for peak, top, cap in zip(peaks, tops, self.limits, strict=True):
            near = peak > (1.0 - NEAR) * cap
            with np.errstate(divide="ignore", invalid="ignore"):
                targets.append(np.where(near & (top > 0),
                                        cap * factor * (top / peak) ** OVERCORRECT, np.inf))
        for g, r in zip(nlp.GROUPS, self.rows, strict=True):
            target = targets[g.kind]
            if g.where == "point":
                _lower_points(r, target)
            elif g.where == "ends":
                np.minimum(r, np.repeat(target[self.ends], _TAUS, axis=0), out=r)
                r[self.free] = np.inf
            else:
                np.minimum(r, target, out=r)
        _lower_points(self.v, targets[nlp.VELOCITY])

    def scale(self) -> list[np.ndarray]:
        """Per kind (velocity, acceleration, jerk), per joint the smallest factor a bound was
        multiplied by (1 = not tightened)."""
        low = [self.v / self.limits[nlp.VELOCITY], np.inf, np.inf]
        for g, r in zip(nlp.GROUPS, self.rows, strict=True):
            with np.errstate(invalid="ignore"):
                low[g.kind] = np.minimum(low[g.kind], np.min(r / self.limits[g.kind], axis=0))
        return [np.minimum(np.min(np.atleast_2d(x), axis=0), 1.0) for x in low]


def _lower_points(point: np.ndarray, target: np.ndarray) -> None:
    """Lower grid point bounds (N + 1, dof) to the per-interval targets on either side."""
    np.minimum(point[:-1], target, out=point[:-1])
    np.minimum(point[1:], target, out=point[1:])


def _per_interval(group: nlp.Group, values: np.ndarray, n: int, ends, reduce) -> np.ndarray:
    """A group's values (N + 1, N or E * T rows, dof) as (N, dof) per interval: a grid point
    counts for both its intervals, the rows inside an end interval for it (``reduce`` them,
    ``np.maximum`` or ``np.logical_or``); the other intervals get zeros."""
    if group.where == "point":
        return reduce(values[:-1], values[1:])
    if group.where == "ends":
        out = np.zeros((n, values.shape[1]), dtype=values.dtype)
        out[ends] = reduce.reduce(values.reshape(len(ends), _TAUS, -1), axis=1)
        return out
    return values


def constrained_tops(rows, v, d1, bounds: Bounds) -> list[np.ndarray]:
    """Per interval and joint, the largest |velocity|, |acceleration|, |jerk| at its
    constrained times (where a bound applies), three (N, dof)."""
    n = len(v) - 1
    vel = np.abs(d1) * v[:, None]
    tops = [np.maximum(vel[:-1], vel[1:]), np.zeros_like(vel[:-1]), np.zeros_like(vel[:-1])]
    for g, r, b in zip(nlp.GROUPS, rows, bounds.rows, strict=True):
        mag = np.where(np.isfinite(b), np.abs(r), 0.0)
        tops[g.kind] = np.maximum(tops[g.kind],
                                  _per_interval(g, mag, n, bounds.ends, np.maximum))
    return tops


def ratios(rows, bounds: Bounds) -> list[np.ndarray]:
    """|value| / bound of every group's rows (0 where unbounded)."""
    return [np.abs(r) / c for r, c in zip(rows, bounds.rows, strict=True)]


def choose(rel, k: int, peaks=None) -> tuple[np.ndarray, np.ndarray]:
    """The k joints nearest to (or furthest over) their bounds at every grid point (N + 1, k)
    and on every interval (N, k), from every joint's row ratios ``rel`` (and the peak
    ratios, per kind (N, dof), between the constrained times)."""
    pt = np.maximum.reduce([r for g, r in zip(nlp.GROUPS, rel, strict=True)
                            if g.where == "point"])
    iv = np.maximum.reduce([r for g, r in zip(nlp.GROUPS, rel, strict=True) if g.per_interval])
    if peaks is not None:
        iv = np.maximum.reduce([iv, *peaks])
        _raise_points(pt, peaks[nlp.ACCELERATION])
    pick = lambda r: np.sort(np.argsort(-r, axis=1, kind="stable")[:, :k], axis=1)  # noqa: E731
    return pick(pt), pick(iv)


def _raise_points(point: np.ndarray, per_interval: np.ndarray) -> None:
    np.maximum(point[:-1], per_interval, out=point[:-1])
    np.maximum(point[1:], per_interval, out=point[1:])


def row_keys(pt: np.ndarray, iv: np.ndarray, dof: int) -> np.ndarray:
    """One key per row of the NLP, in its order: its group, grid point or interval (or row
    inside the end intervals) and joint; the residuals' keys are negative. Rows of two
    choices of joints with one key are the same constraint."""
    n = iv.shape[0]
    per_end = len(nlp.end_intervals(n)) * _TAUS
    keys = []
    for g, group in enumerate(nlp.GROUPS):
        if group.where == "ends":
            index, joint = np.tile(np.arange(per_end), dof), np.repeat(np.arange(dof), per_end)
        else:
            sel = pt if group.where == "point" else iv
            index, joint = np.tile(np.arange(sel.shape[0]), sel.shape[1]), sel.ravel("F")
        keys.append((g * (n + 1) + index) * dof + joint)
    return np.concatenate(keys + [-1 - np.arange(n)])


def carry_multipliers(lam_g: np.ndarray, old_keys: np.ndarray, new_keys: np.ndarray):
    """The constraint multipliers of a solve for the next one: a row's own where it is in
    both (by :func:`row_keys`), zero for a new row."""
    out = np.zeros(len(new_keys))
    _, old, new = np.intersect1d(old_keys, new_keys, assume_unique=True, return_indices=True)
    out[new] = lam_g[old]
    return out


def locate(rows, bounds: Bounds) -> str:
    """The most violated constraint, named by kind, grid point or interval, and joint."""
    best, text = -np.inf, "none"
    for g, rel in zip(nlp.GROUPS, ratios(rows, bounds), strict=True):
        k, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
        if rel[k, j] - 1.0 > best:
            best = float(rel[k, j] - 1.0)
            where = (f"{bounds.ends[k // _TAUS]} (at {nlp.END_ROW_TAUS[k % _TAUS]:g} of its "
                     "duration)" if g.where == "ends" else f"{k}")
            text = f"{g.name} {where}, joint {j} ({rel[k, j]:.4g} x its limit)"
    return text


def binding(rows, bounds: Bounds, v, d1, ds, length) -> list[float]:
    """Fraction of the path length whose interval has a velocity / acceleration / jerk bound
    active (within BINDING_RTOL) at one of its constrained times."""
    tight = 1.0 - BINDING_RTOL
    n = len(ds)
    vel_pt = np.abs(d1) * v[:, None] >= tight * bounds.v
    active = [vel_pt[:-1] | vel_pt[1:], np.zeros((n, 1), bool), np.zeros((n, 1), bool)]
    for g, rel in zip(nlp.GROUPS, ratios(rows, bounds), strict=True):
        active[g.kind] = active[g.kind] | _per_interval(g, rel >= tight, n, bounds.ends,
                                                        np.logical_or)
    return [float(np.sum(ds[np.any(m, axis=1)]) / length) for m in active]


def slowdown_to(rows, bounds: Bounds) -> float:
    """The time factor lambda >= 1 that brings every row within its bound (velocity,
    acceleration and jerk scale by 1 / lambda, 1 / lambda^2, 1 / lambda^3; unbounded rows
    do not count)."""
    lam = 1.0
    for g, r, c in zip(nlp.GROUPS, rows, bounds.rows, strict=True):
        with np.errstate(invalid="ignore"):
            ratio = float(np.nanmax(np.abs(r) / c))
        if np.isfinite(ratio):
            lam = max(lam, ratio ** (1.0 / (g.kind + 1)))
    return lam
