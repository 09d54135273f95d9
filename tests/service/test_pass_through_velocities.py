"""Start/end velocities alone are not pass-through velocities (cubic_given_velocities)."""

import numpy as np
from isochron.v1 import isochron_pb2 as pb
from scipy.interpolate import CubicHermiteSpline

from service.config import ServerConfig
from service.convert import build_problem
from service.validate import validate_plan
from solvers.plan import plan
from solvers.problem import Deadline


def _request(velocities):
    points = [pb.JointPoint(positions=[p]) for p in (0.0, 1.0, 0.5)]
    for point, v in zip(points, velocities, strict=True):
        if v is not None:
            point.velocities.append(v)
    return pb.PlanRequest(
        joint_waypoints=pb.JointWaypoints(joint_names=["a"], points=points),
        limits=[pb.JointLimits(joint_name="a", max_velocity=2.0, max_acceleration=4.0)],
        methods=["cubic_given_velocities"])


def _result(velocities):
    problem, _ = build_problem(validate_plan(_request(velocities), ServerConfig()),
                               Deadline.none())
    return plan(problem, ["cubic_given_velocities"])[0], problem


def test_start_and_end_velocities_alone_do_not_make_zero_pass_through_velocities():
    result, problem = _result([0.3, None, -0.2])
    assert result.status == "NOT_APPLICABLE"
    np.testing.assert_allclose(problem.start_velocity, [0.3])
    np.testing.assert_allclose(problem.end_velocity, [-0.2])


def test_given_pass_through_velocities_are_the_hermite_cubic_through_them():
    result, problem = _result([0.0, 0.0, 0.0])  # all zero, given explicitly: still given
    assert result.status == "OK"
    times = result.solution.waypoint_times
    oracle = CubicHermiteSpline(times, [0.0, 1.0, 0.5], [0.0, 0.0, 0.0])
    t = np.linspace(0.0, times[-1], 101)
    np.testing.assert_allclose(result.trajectory.evaluate(t)[:, 0], oracle(t), atol=1e-12)
