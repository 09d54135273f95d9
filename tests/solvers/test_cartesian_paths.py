"""Cartesian path geometry (lecture eq. 3 and §5's lines and circles), closed-form oracles."""

from __future__ import annotations

import numpy as np
import pytest

from solvers.cartesian.paths import ArcSegment, LineSegment, Path, Waypoint
from solvers.problem import SolverError

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def test_line_is_lecture_eq3_at_constant_speed():
    p0, p1 = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.2, 0.1])
    line = LineSegment(p0, p1)
    u = np.linspace(0, 1, 7)
    np.testing.assert_allclose(line.position(u), p0 + u[:, None] * (p1 - p0))
    assert line.length == pytest.approx(np.linalg.norm(p1 - p0))


def test_arc_through_three_points_passes_through_them_at_constant_radius():
    rng = np.random.default_rng(0)
    for _ in range(20):
        center = rng.normal(size=3)
        radius = rng.uniform(0.1, 1.0)
        e1, e2 = np.linalg.qr(rng.normal(size=(3, 2)))[0].T
        angles = np.sort(rng.uniform(0.1, 6.0, size=2))
        pts = [center + radius * (np.cos(a) * e1 + np.sin(a) * e2) for a in (0.0, *angles)]
        arc = ArcSegment.through(pts[0], pts[1], pts[2], index=1)
        u = np.linspace(0, 1, 2001)
        xyz = arc.position(u)
        np.testing.assert_allclose(np.linalg.norm(xyz - center, axis=1), radius, rtol=1e-9)
        np.testing.assert_allclose(xyz[0], pts[0], atol=1e-12)
        np.testing.assert_allclose(xyz[-1], pts[2], atol=1e-9)
        # the via point lies on the arc, at the fraction of the sweep its angle gives
        np.testing.assert_allclose(arc.position(np.array([angles[0] / angles[1]]))[0], pts[1],
                                   atol=1e-9)
        assert arc.sweep == pytest.approx(angles[1], rel=1e-9)  # through via: the long way
        # arc-length parametrisation: |dp/du| == r * sweep everywhere
        np.testing.assert_allclose(np.linalg.norm(arc.d1(u), axis=1), radius * angles[1])


def test_arc_about_centre_takes_the_short_way():
    c = np.array([0.5, 0.0, 0.2])
    p0, p1 = c + [0.3, 0.0, 0.0], c + [0.0, -0.3, 0.0]
    arc = ArcSegment.about(p0, c, p1, index=3)
    assert arc.sweep == pytest.approx(np.pi / 2)
    mid = arc.position(np.array([0.5]))[0]
    np.testing.assert_allclose(mid, c + 0.3 * np.array([np.sqrt(0.5), -np.sqrt(0.5), 0]),
                               atol=1e-12)


def test_arc_derivatives_match_finite_differences():
    arc = ArcSegment.through([1.0, 0, 0], [0, 1.0, 0.2], [-1.0, 0.1, 0], index=1)
    u = np.linspace(0.1, 0.9, 9)
    h = 1e-6
    np.testing.assert_allclose(arc.d1(u), (arc.position(u + h) - arc.position(u - h)) / (2 * h),
                               atol=1e-6)
    np.testing.assert_allclose(arc.d2(u), (arc.d1(u + h) - arc.d1(u - h)) / (2 * h), atol=1e-5)


@pytest.mark.parametrize("bad, reason, index", [
    (dict(shape="arc_through", arc_via=np.array([0.5, 0.0, 0.0])), "SINGULAR_PATH", 1),
    (dict(shape="arc_through", arc_via=np.array([1.0, 0.0, 0.0])), "INVALID_PATH", 1),
    (dict(shape="arc_center", arc_center=np.array([0.4, 0.3, 0.0])), "INVALID_PATH", 1),
    (dict(shape="arc_center", arc_center=np.array([0.2, 0.0, 0.0])), "INVALID_PATH", 1),
    (dict(shape="arc_center", arc_center=np.array([0.5, 0.0, 0.0])), "SINGULAR_PATH", 1),
    (dict(shape="arc_through"), "INVALID_PATH", 1),
])
def test_degenerate_arcs_are_errors_naming_the_point(bad, reason, index):
    pts = [Waypoint(np.zeros(3), IDENTITY), Waypoint(np.array([1.0, 0, 0]), IDENTITY, **bad)]
    with pytest.raises(SolverError) as err:
        Path(pts)
    assert err.value.reason == reason
    assert f"point {index}" in err.value.message


def test_repeated_pose_is_invalid_but_pure_reorientation_is_a_segment():
    a = Waypoint(np.zeros(3), IDENTITY)
    with pytest.raises(SolverError) as err:
        Path([a, Waypoint(np.array([0.1, 0, 0]), IDENTITY), Waypoint(np.array([0.1, 0, 0]),
                                                                     IDENTITY)])
    assert err.value.reason == "INVALID_PATH" and "point 2" in err.value.message
    turned = Waypoint(np.zeros(3), np.array([0.0, 0.0, np.sin(0.25), np.cos(0.25)]))
    path = Path([a, turned])
    assert path.total_extent == pytest.approx(0.1 * 0.5)


def test_path_parameter_is_normalised_arc_length_across_segments():
    pts = [Waypoint(np.zeros(3), IDENTITY), Waypoint(np.array([0.3, 0, 0]), IDENTITY),
           Waypoint(np.array([0.3, 0.1, 0]), IDENTITY)]
    path = Path(pts)
    np.testing.assert_allclose(path.boundaries, [0, 0.75, 1.0])
    s = np.linspace(0, 1, 401)
    xyz = path.positions(s)
    step = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    np.testing.assert_allclose(step, 0.4 / 400, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(path.corners(), [1])


@pytest.mark.parametrize("kind", ["slerp", "euler_zyz", "matrix_diagnostic"])
def test_vectorised_path_evaluation_matches_each_segment_evaluated_alone(kind):
    """The path evaluates every segment at once (one set of array operations); the oracle is
    each segment's and each orientation interpolator's own formula at its own u."""
    from scipy.spatial.transform import Rotation

    pos = [np.array(p) for p in ([0.5, 0, 0.25], [0.2, 0, 0.25], [0.2, 0, 0.2],
                                 [0.3, 0.1, 0.3], [0.3, 0.1, 0.3])]
    quat = [Rotation.from_rotvec(v).as_quat() for v in
            ([0, 0, 0], [0, 0, 1.0], [0.3, -0.2, 1.0], [0.3, -0.2, 1.0], [1.0, 0.5, 0.2])]
    shapes = ["line", "arc_through", "line", "arc_center", "line"]
    pts = [Waypoint(pos[0], quat[0]),
           Waypoint(pos[1], quat[1], shapes[1], arc_via=np.array([0.35, 0.15, 0.25])),
           Waypoint(pos[2], quat[2]),
           Waypoint(np.array([0.4, 0.2, 0.2]), quat[3], shapes[3],
                    arc_center=np.array([0.4, 0.0, 0.2])),
           Waypoint(np.array([0.4, 0.2, 0.2]), quat[4])]  # a pure re-orientation
    path = Path(pts, kind)
    rng = np.random.default_rng(3)
    s = np.concatenate([rng.uniform(0.0, 1.0, 400), path.boundaries])
    got_p, got_r = path.poses(s)
    got_t = path.tangents(s)
    for i, si in enumerate(s):
        k = min(int(np.searchsorted(path.boundaries, si, side="right")) - 1,
                path.n_segments - 1)
        w = path.boundaries[k + 1] - path.boundaries[k]
        u = np.array([(si - path.boundaries[k]) / w])
        seg = path.segments[k]
        rot = path.rotations[k]  # the interpolator's own formula
        np.testing.assert_allclose(got_p[i], seg.position(u)[0], atol=1e-14)
        np.testing.assert_allclose(got_t[i], seg.d1(u)[0] / w, atol=1e-13)
        np.testing.assert_allclose(got_r[i], rot.rotations(u)[0], atol=1e-14)
        if kind != "matrix_diagnostic":
            v = path.velocity(np.array([si]))[0]
            np.testing.assert_allclose(v[3:], rot.angular_velocity(u)[0] / w, atol=1e-13)


@pytest.mark.parametrize("axes", [[0, 1, 2], [0, 1]])
def test_closed_form_nearest_point_of_a_segment_matches_a_dense_search(axes):
    """PathTable.nearest_u against a brute-force search over 20001 points of the segment's
    parameter range: never farther than the densest sample (an exact minimiser), and a point
    of the segment in the range. The line (segment 1) with either axis set, the arc
    (segment 0) with all three axes."""
    path = Path([Waypoint(np.array([0.5, 0.0, 0.25]), np.array([0, 0, 0, 1.0])),
                 Waypoint(np.array([0.2, 0.0, 0.25]), np.array([0, 0, 0, 1.0]),
                          "arc_through", arc_via=np.array([0.35, 0.15, 0.3])),
                 Waypoint(np.array([0.2, 0.1, 0.1]), np.array([0, 0, 0, 1.0]))])
    table = path.table
    rng = np.random.default_rng(11)
    segments = [1] if len(axes) < 3 else [0, 1]  # the line; an arc needs all three axes
    for k in segments:
        x = rng.normal([0.3, 0.05, 0.2], 0.1, (60, 3))
        lo = rng.uniform(0.0, 0.6, 60)
        hi = np.minimum(lo + rng.uniform(0.05, 0.6, 60), 1.0)
        kk = np.full(60, k)
        u = table.nearest_u(kk, x, axes, lo, hi)
        assert np.all((u >= lo - 1e-15) & (u <= hi + 1e-15))
        got = np.linalg.norm((x - table.position(kk, u))[:, axes], axis=1)
        for i in range(60):
            grid = np.linspace(lo[i], hi[i], 20001)
            pts = table.position(np.full(grid.size, k), grid)
            dense = np.min(np.linalg.norm((pts - x[i])[:, axes], axis=1))
            assert got[i] <= dense + 1e-12
