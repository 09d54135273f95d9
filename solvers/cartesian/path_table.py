"""Every segment of a :class:`~solvers.cartesian.paths.Path` evaluated at once, vectorised.

The segments and orientation interpolators of :mod:`solvers.cartesian.paths` and
:mod:`solvers.cartesian.orientation` each map their own parameter u; a path evaluated at
many path parameters spans several segments. This table holds their coefficients as arrays
indexed by segment, so positions, tangents and orientations of any mix of segments come from
one set of array operations, with no loop over segments (the knot search and the deviation
measure call them thousands of times per Plan).

Positions: ``p(u) = base + lin u + cosv cos(phi u) + sinv sin(phi u)``: a line has
``base = p0, lin = p1 - p0`` and no harmonic part; an arc ``base = c``, ``cosv = r e1``,
``sinv = r e2``, ``phi`` its sweep (the formulas of ``LineSegment`` and ``ArcSegment``).
Orientations: SLERP ``R0 Rot(k, u theta)`` (Rodrigues), Z-Y-Z Euler angles interpolated
linearly, or the element-wise matrix blend of the diagnostic, as the interpolators define.
"""

from __future__ import annotations

import numpy as np

from solvers.cartesian import orientation as ori
from solvers.cartesian.rows import row_dot
from solvers.problem import Reason, SolverError


class PathTable:
    """Segment coefficients of a path as arrays; all methods take (segment index, u) arrays."""

    def __init__(self, segments, rotations, kind: str) -> None:
        n = len(segments)
        self.base, self.lin = np.zeros((n, 3)), np.zeros((n, 3))
        self.cosv, self.sinv = np.zeros((n, 3)), np.zeros((n, 3))
        self.phi = np.zeros(n)
        for k, seg in enumerate(segments):
            if seg.shape == "line":
                self.base[k], self.lin[k] = seg.p0, seg.p1 - seg.p0
            else:
                self.base[k] = seg.center
                self.cosv[k], self.sinv[k] = seg.radius * seg.e1, seg.radius * seg.e2
                self.phi[k] = seg.sweep
        self.arcs = bool(np.any(self.phi != 0.0))
        self.kind = kind
        if kind == "slerp":
            self.r0 = np.array([r.r0 for r in rotations])
            self.axis = np.array([r.axis_body for r in rotations])
            self.angle = np.array([r.angle for r in rotations])
            self.still = bool(np.all(self.angle == 0.0))  # no segment turns the tool
            self.omega = np.array([r.angle * r.axis_world for r in rotations])
        elif kind == "euler_zyz":
            self.a0 = np.array([r.a0 for r in rotations])
            self.da = np.array([r.a1 - r.a0 for r in rotations])
        elif kind == "matrix_diagnostic":
            self.r0 = np.array([r.r0 for r in rotations])
            self.r1 = np.array([r.r1 for r in rotations])
        else:  # pragma: no cover - Path only builds the three kinds of orientation.make
            raise SolverError(Reason.INVALID_PATH, f"unknown orientation interpolation {kind!r}")

    # ------------------------------------------------------------------ position
    def position(self, k: np.ndarray, u: np.ndarray) -> np.ndarray:
        out = self.base[k] + self.lin[k] * u[:, None]
        if self.arcs:
            a = self.phi[k] * u
            out += self.cosv[k] * np.cos(a)[:, None] + self.sinv[k] * np.sin(a)[:, None]
        return out

    def d1(self, k: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dp/du, (m, 3)."""
        out = self.lin[k].copy()
        if self.arcs:
            phi = self.phi[k]
            a = phi * u
            out += phi[:, None] * (self.sinv[k] * np.cos(a)[:, None]
                                   - self.cosv[k] * np.sin(a)[:, None])
        return out

    def d2(self, k: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d2p/du2, (m, 3)."""
        if not self.arcs:
            return np.zeros((len(u), 3))
        phi = self.phi[k]
        a = phi * u
        return -(phi**2)[:, None] * (self.cosv[k] * np.cos(a)[:, None]
                                     + self.sinv[k] * np.sin(a)[:, None])

    # ------------------------------------------------------------------ nearest point
    def closed_form(self, axes) -> bool:
        """True when :meth:`nearest_u` is exact for distances over ``axes``: lines always
        (a projected line is a line), arcs when all three position axes count."""
        return not self.arcs or len(axes) == 3

    def nearest_u(self, k: np.ndarray, x: np.ndarray, axes, u_lo: np.ndarray,
                  u_hi: np.ndarray) -> np.ndarray:
        """The segment parameter in [u_lo, u_hi] of segment k nearest to each position x
        (m, 3), distances over ``axes`` (:meth:`closed_form` must hold).

        A line: the projection ``(x - p0) . d / |d|^2`` clipped to the range (the distance
        is convex in u); a segment that does not move the tool in ``axes`` keeps u_lo. An
        arc: the angle of x about the centre in the arc's plane, clipped to the range in
        both of its 2 pi turns (the distance falls monotonically towards that angle along
        the circle), the one nearer in angle.
        """
        d = self.lin[k][:, axes]
        rel = x[:, axes] - self.base[k][:, axes]
        dd = row_dot(d, d)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(dd > 1e-30, row_dot(rel, d) / dd, u_lo)
        u = np.minimum(np.maximum(u, u_lo), u_hi)
        arc = self.phi[k] > 0.0
        if not np.any(arc):
            return u
        ka, xa, lo, hi = k[arc], x[arc], u_lo[arc], u_hi[arc]
        rel = xa - self.base[ka]
        ang = np.arctan2(row_dot(rel, self.sinv[ka]), row_dot(rel, self.cosv[ka]))
        phi = self.phi[ka]
        c1 = np.minimum(np.maximum(ang / phi, lo), hi)
        c2 = np.minimum(np.maximum((ang + 2.0 * np.pi) / phi, lo), hi)
        # the nearer point of the circle is the one nearer in angle (wrapped to [0, pi])
        d1 = np.abs(np.mod(c1 * phi - ang + np.pi, 2.0 * np.pi) - np.pi)
        d2 = np.abs(np.mod(c2 * phi - ang + np.pi, 2.0 * np.pi) - np.pi)
        u[arc] = np.where(d2 < d1, c2, c1)
        return u

    # ------------------------------------------------------------------ orientation
    def rotation(self, k: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(m, 3, 3) orientations (the diagnostic's blended matrices are not rotations)."""
        if self.kind == "slerp":
            if self.still:
                return self.r0[k]
            return self.r0[k] @ _rodrigues(self.axis[k], self.angle[k] * u)
        if self.kind == "euler_zyz":
            return ori.zyz_to_matrix(self.a0[k] + self.da[k] * u[:, None])
        w = u[:, None, None]
        return (1.0 - w) * self.r0[k] + w * self.r1[k]

    def angular_velocity(self, k: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Base-frame angular velocity per unit u, (m, 3)."""
        if self.kind == "slerp":
            return self.omega[k]
        if self.kind == "euler_zyz":
            a = self.a0[k] + self.da[k] * u[:, None]
            d = self.da[k]
            phi, theta = a[:, 0], a[:, 1]
            sp, cp, st = np.sin(phi), np.cos(phi), np.sin(theta)
            y_axis = np.stack([-sp, cp, np.zeros_like(phi)], axis=1)
            z_axis = np.stack([cp * st, sp * st, np.cos(theta)], axis=1)
            out = d[:, 1:2] * y_axis + d[:, 2:3] * z_axis
            out[:, 2] += d[:, 0]
            return out
        raise SolverError(Reason.NOT_APPLICABLE, "element-wise matrix interpolation has no angular "
                          "velocity: its matrices are not rotations", not_applicable=True)

    def angular_acceleration(self, k: np.ndarray, u: np.ndarray,
                             du: float = 1e-6) -> np.ndarray:
        if self.kind == "slerp":
            return np.zeros((len(u), 3))
        return (self.angular_velocity(k, u + du) - self.angular_velocity(k, u - du)) / (2 * du)


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rot(axis, angle) for unit axes (m, 3) and angles (m,): (m, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    v = 1.0 - c
    r = np.empty((len(angle), 3, 3))
    r[:, 0, 0] = c + x * x * v
    r[:, 0, 1] = x * y * v - z * s
    r[:, 0, 2] = x * z * v + y * s
    r[:, 1, 0] = y * x * v + z * s
    r[:, 1, 1] = c + y * y * v
    r[:, 1, 2] = y * z * v - x * s
    r[:, 2, 0] = z * x * v - y * s
    r[:, 2, 1] = z * y * v + x * s
    r[:, 2, 2] = c + z * z * v
    return r
