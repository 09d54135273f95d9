"""Cartesian paths of the tool: lines (lecture eq. 3) and circular arcs (lecture §5).

Each segment is a function of its own parameter ``u in [0, 1]``, proportional to arc length
(a line is ``p0 + u (p1 - p0)``, eq. 3; an arc turns at a constant rate), with the first
and second derivatives with respect to u. The orientation travels along the segment by one
of :mod:`solvers.cartesian.orientation`'s interpolators, also constant-rate in u for SLERP.

A :class:`Path` chains the segments over the request's points and defines the **path
parameter** ``s in [0, 1]`` of the whole path: segment i covers ``[S_i, S_{i+1}]`` with a
width proportional to its *extent* ``L_i = max(length_i, rho * angle_i)`` (length in m,
rotation angle in rad, ``rho`` = :data:`ROTATION_LENGTH` m/rad), so s is the normalised
arc length on every segment that moves the tool, and pure re-orientations still get a share.

Degenerate input is a :class:`SolverError` naming the point index:
``INVALID_PATH`` (a repeated pose, a missing or non-finite arc point, an arc centre not
equidistant from the ends, an arc centre coinciding with an end), ``SINGULAR_PATH`` (three
collinear arc points, a half-turn about a centre: the arc's plane is undefined).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from solvers.cartesian import orientation as ori
from solvers.cartesian.path_table import PathTable
from solvers.problem import Reason, SolverError

#: m of path extent counted per rad of rotation, for segments that mostly re-orient the tool
ROTATION_LENGTH = 0.1
#: positions closer than this (m) are the same point
POINT_TOL = 1e-9
#: relative tolerance on the arc radius at the two ends (arc about a centre)
RADIUS_RTOL = 1e-6


class LineSegment:
    """p(u) = p0 + u (p1 - p0), lecture eq. 3 with u = (t - t_i) / (t_f - t_i)."""

    shape = "line"

    def __init__(self, p0: np.ndarray, p1: np.ndarray) -> None:
        self.p0 = np.asarray(p0, dtype=float)
        self.p1 = np.asarray(p1, dtype=float)
        self.length = float(np.linalg.norm(self.p1 - self.p0))

    def position(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return self.p0[None, :] + u[:, None] * (self.p1 - self.p0)[None, :]

    def d1(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return np.broadcast_to(self.p1 - self.p0, (u.shape[0], 3))

    def d2(self, u: np.ndarray) -> np.ndarray:
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return np.zeros((u.shape[0], 3))


class ArcSegment:
    """p(u) = c + r (cos(u Phi) e1 + sin(u Phi) e2): a circular arc swept at a constant rate.

    ``e1`` points from the centre to the start, ``e2`` is in the plane, normal to e1, in the
    direction of travel; ``Phi`` in (0, 2 pi) is the swept angle (length = r Phi).
    """

    shape = "arc"

    def __init__(self, center: np.ndarray, e1: np.ndarray, e2: np.ndarray, radius: float,
                 sweep: float) -> None:
        self.center = np.asarray(center, dtype=float)
        self.e1, self.e2 = np.asarray(e1, dtype=float), np.asarray(e2, dtype=float)
        self.radius, self.sweep = float(radius), float(sweep)
        self.normal = np.cross(self.e1, self.e2)
        self.length = self.radius * self.sweep

    @classmethod
    def through(cls, p0: np.ndarray, via: np.ndarray, p1: np.ndarray, index: int) -> ArcSegment:
        """The arc from p0 through ``via`` to p1 (index: the point the segment leads to)."""
        p0, via, p1 = (np.asarray(p, dtype=float) for p in (p0, via, p1))
        if not np.all(np.isfinite(via)):
            raise SolverError(Reason.INVALID_PATH,
                              f"point {index}: arc_via is missing or not finite",
                              index=index)
        for name, a, b in (("start and via", p0, via), ("via and end", via, p1),
                           ("start and end", p0, p1)):
            if np.linalg.norm(a - b) <= POINT_TOL:
                raise SolverError(Reason.INVALID_PATH,
                                  f"point {index}: arc {name} points coincide ({a.tolist()})",
                                  index=index)
        a, b = p0 - via, p1 - via
        axb = np.cross(a, b)
        n2 = float(axb @ axb)
        scale = float(np.linalg.norm(a) * np.linalg.norm(b))
        if n2 <= (1e-9 * scale) ** 2:
            raise SolverError(Reason.SINGULAR_PATH, f"point {index}: the three arc points "
                              f"{p0.tolist()}, {via.tolist()}, {p1.tolist()} are collinear: "
                              "no circle passes through them", index=index)
        center = via + np.cross(float(a @ a) * b - float(b @ b) * a, axb) / (2.0 * n2)
        radius = float(np.linalg.norm(p0 - center))
        # travel p0 -> via -> p1 counter-clockwise about n = (via - p0) x (p1 - p0)
        normal = np.cross(via - p0, p1 - p0)
        normal /= np.linalg.norm(normal)
        e1 = (p0 - center) / radius
        e2 = np.cross(normal, e1)
        d = p1 - center
        sweep = float(np.arctan2(d @ e2, d @ e1)) % (2.0 * np.pi)
        return cls(center, e1, e2, radius, sweep)

    @classmethod
    def about(cls, p0: np.ndarray, center: np.ndarray, p1: np.ndarray, index: int) -> ArcSegment:
        """The short arc from p0 to p1 about ``center`` (both ends must be at the same radius)."""
        p0, center, p1 = (np.asarray(p, dtype=float) for p in (p0, center, p1))
        if not np.all(np.isfinite(center)):
            raise SolverError(Reason.INVALID_PATH,
                              f"point {index}: arc_center is missing or not finite", index=index)
        r0, r1 = float(np.linalg.norm(p0 - center)), float(np.linalg.norm(p1 - center))
        if min(r0, r1) <= POINT_TOL:
            raise SolverError(Reason.INVALID_PATH,
                              f"point {index}: arc centre coincides with an end",
                              index=index)
        if abs(r0 - r1) > RADIUS_RTOL * max(r0, r1) + POINT_TOL:
            raise SolverError(Reason.INVALID_PATH,
                              f"point {index}: arc centre {center.tolist()} is "
                              f"not equidistant from the ends (radii {r0:.9g} m and {r1:.9g} m)",
                              index=index)
        if np.linalg.norm(p1 - p0) <= POINT_TOL:
            raise SolverError(Reason.INVALID_PATH, f"point {index}: arc about a centre with "
                              "coincident ends (a full circle is ambiguous: use arc_via)",
                              index=index)
        e1 = (p0 - center) / r0
        d = (p1 - center) / r1
        cross = np.cross(e1, d)
        s = float(np.linalg.norm(cross))
        c = float(e1 @ d)
        if s <= 1e-9 and c < 0:
            raise SolverError(Reason.SINGULAR_PATH, f"point {index}: the ends are diametrically "
                              "opposite about the centre: the arc's plane is undefined "
                              "(use arc_via)", index=index)
        normal = cross / s
        e2 = np.cross(normal, e1)
        sweep = float(np.arctan2(s, c))  # in (0, pi): the short way
        return cls(center, e1, e2, 0.5 * (r0 + r1), sweep)

    def position(self, u: np.ndarray) -> np.ndarray:
        a = self.sweep * np.atleast_1d(np.asarray(u, dtype=float))[:, None]
        return self.center + self.radius * (np.cos(a) * self.e1 + np.sin(a) * self.e2)

    def d1(self, u: np.ndarray) -> np.ndarray:
        a = self.sweep * np.atleast_1d(np.asarray(u, dtype=float))[:, None]
        return self.radius * self.sweep * (-np.sin(a) * self.e1 + np.cos(a) * self.e2)

    def d2(self, u: np.ndarray) -> np.ndarray:
        a = self.sweep * np.atleast_1d(np.asarray(u, dtype=float))[:, None]
        return -self.radius * self.sweep**2 * (np.cos(a) * self.e1 + np.sin(a) * self.e2)


@dataclass(frozen=True)
class Waypoint:
    """One pose of the path and the shape of the segment that leads to it."""

    position: np.ndarray  # (3,), m
    quaternion: np.ndarray  # (4,), x y z w
    shape: str = "line"  # "line" | "arc_through" | "arc_center"
    arc_via: np.ndarray | None = None
    arc_center: np.ndarray | None = None


class Path:
    """A multi-segment tool path over the waypoints, with the path parameter s in [0, 1].

    Attributes
    ----------
    segments : list of LineSegment | ArcSegment, length n - 1
    rotations : list of orientation interpolators, one per segment
    boundaries : ndarray (n,), the path parameter S_i of each waypoint (0 ... 1)
    extents : ndarray (n - 1,), L_i in m
    """

    def __init__(self, points: Sequence[Waypoint], orientation: str = "slerp") -> None:
        if len(points) < 2:
            raise SolverError(Reason.INVALID_PATH, "a Cartesian path needs at least two points")
        self.orientation = orientation
        self.points = list(points)
        qs = [ori.normalize_quaternion(p.quaternion, i) for i, p in enumerate(points)]
        for i, p in enumerate(points):
            if np.shape(p.position) != (3,) or not np.all(np.isfinite(p.position)):
                raise SolverError(Reason.INVALID_PATH,
                                  f"point {i}: position is not 3 finite numbers",
                                  index=i)
        self.segments, self.rotations = [], []
        extents = []
        for i in range(1, len(points)):
            p0, p1 = np.asarray(points[i - 1].position, float), np.asarray(points[i].position,
                                                                             float)
            shape = points[i].shape or "line"
            if shape == "line":
                seg = LineSegment(p0, p1)
            elif shape == "arc_through":
                via = points[i].arc_via
                seg = ArcSegment.through(p0, np.full(3, np.nan) if via is None else via, p1, i)
            elif shape == "arc_center":
                c = points[i].arc_center
                seg = ArcSegment.about(p0, np.full(3, np.nan) if c is None else c, p1, i)
            else:
                raise SolverError(Reason.INVALID_PATH,
                                  f"point {i}: unknown segment shape {shape!r}",
                                  index=i)
            rot = ori.make(orientation, qs[i - 1], qs[i])
            extent = max(seg.length, ROTATION_LENGTH * rot.total_angle())
            if extent <= POINT_TOL:
                raise SolverError(Reason.INVALID_PATH, f"point {i} repeats point {i - 1} (same "
                                  "position and orientation): a zero-length segment", index=i)
            self.segments.append(seg)
            self.rotations.append(rot)
            extents.append(extent)
        self.extents = np.array(extents)
        self.boundaries = np.concatenate([[0.0], np.cumsum(self.extents)]) / self.extents.sum()
        self.boundaries[-1] = 1.0
        self._widths = np.diff(self.boundaries)
        self.table = PathTable(self.segments, self.rotations, orientation)

    # ------------------------------------------------------------------ parameters
    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def total_extent(self) -> float:
        """Sum of the segment extents, m."""
        return float(self.extents.sum())

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment index and local u of path parameters s (clipped to [0, 1]). (m,) each."""
        # np.minimum / np.maximum: the same as np.clip, cheaper on the short arrays of the
        # knot search
        s = np.minimum(np.maximum(np.atleast_1d(np.asarray(s, dtype=float)), 0.0), 1.0)
        idx = np.minimum(np.maximum(np.searchsorted(self.boundaries, s, side="right") - 1, 0),
                         self.n_segments - 1)
        u = np.minimum(np.maximum((s - self.boundaries[idx]) / self._widths[idx], 0.0), 1.0)
        return idx, u

    # ------------------------------------------------------------------ evaluation
    # (every segment at once: :class:`~solvers.cartesian.path_table.PathTable`)
    def positions(self, s: np.ndarray) -> np.ndarray:
        """Tool positions (m,) -> (m, 3), m."""
        return self.table.position(*self.locate(s))

    def rotations_at(self, s: np.ndarray) -> np.ndarray:
        """Tool orientations (m,) -> (m, 3, 3) (not rotations for the matrix diagnostic)."""
        return self.table.rotation(*self.locate(s))

    def poses(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx, u = self.locate(s)
        return self.table.position(idx, u), self.table.rotation(idx, u)

    def velocity(self, s: np.ndarray) -> np.ndarray:
        """Task velocity per unit s, (m,) -> (m, 6): (dp/ds, omega/ds), base frame.

        At a waypoint (s == S_i) the outgoing segment's value is used, the last point excepted.
        """
        idx, u = self.locate(s)
        return np.concatenate([self.table.d1(idx, u), self.table.angular_velocity(idx, u)],
                              axis=1) / self._widths[idx, None]

    def tangents(self, s: np.ndarray) -> np.ndarray:
        """dp/ds, the position part of :meth:`velocity` alone, (m,) -> (m, 3), m."""
        idx, u = self.locate(s)
        return self.table.d1(idx, u) / self._widths[idx, None]

    def position_tangent(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions, dp/ds) at path parameters s: one segment lookup for both."""
        idx, u = self.locate(s)
        return self.table.position(idx, u), self.table.d1(idx, u) / self._widths[idx, None]

    def acceleration(self, s: np.ndarray) -> np.ndarray:
        """Second derivative per unit s^2, (m,) -> (m, 6): (d2p/ds2, d omega/ds)."""
        idx, u = self.locate(s)
        return np.concatenate([self.table.d2(idx, u),
                               self.table.angular_acceleration(idx, u)],
                              axis=1) / (self._widths[idx, None] ** 2)

    def corners(self, rtol: float = 1e-3) -> np.ndarray:
        """Indices of the interior waypoints where d(pose)/ds jumps (tool must stop there).

        The position rate and ``ROTATION_LENGTH`` times the rotation rate are compared.
        """
        out = []
        w = np.diff(self.boundaries)
        for i in range(1, self.n_segments):
            a, b = self.segments[i - 1], self.segments[i]
            va = np.concatenate([a.d1(np.array([1.0]))[0],
                                 ROTATION_LENGTH * self._omega(i - 1, 1.0)]) / w[i - 1]
            vb = np.concatenate([b.d1(np.array([0.0]))[0],
                                 ROTATION_LENGTH * self._omega(i, 0.0)]) / w[i]
            scale = max(float(np.linalg.norm(va)), float(np.linalg.norm(vb)), 1e-12)
            if np.linalg.norm(va - vb) > rtol * scale + 1e-12:
                out.append(i)
        return np.array(out, dtype=int)

    def _omega(self, k: int, u: float) -> np.ndarray:
        try:
            return self.rotations[k].angular_velocity(np.array([u]))[0]
        except SolverError:
            return np.zeros(3)

    def sample(self, per_segment: int) -> np.ndarray:
        """Path parameters: ``per_segment`` equal steps in every segment, ends included."""
        parts = [np.linspace(a, b, per_segment + 1)[:-1]
                 for a, b in zip(self.boundaries[:-1], self.boundaries[1:], strict=True)]
        return np.concatenate(parts + [[1.0]])
