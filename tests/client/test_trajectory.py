"""The client's own evaluator of the wire format, against closed forms (no server).

Oracles: the cycloid of lecture eq. 16 (``q0 + dq (t/T - sin(2 pi t/T) / (2 pi))``) and its
analytic derivatives; a hand-written cubic; the hold-outside-[0, T] rule of the proto.
"""

from __future__ import annotations

import numpy as np
import pytest
from isochron.v1 import isochron_pb2 as pb
from isochron_client import Trajectory


def _cycloid_message(q0: float, dq: float, duration: float) -> pb.PiecewiseTrajectory:
    # q(t) = q0 + (dq/T) t - dq/(2 pi) sin(2 pi t / T), one piece, one joint.
    w = 2.0 * np.pi / duration
    piece = pb.Piece(joints=[pb.Polynomial(coefficients=[q0, dq / duration],
                                           sine=-dq / (2.0 * np.pi), angular_frequency=w)])
    return pb.PiecewiseTrajectory(breakpoints=[0.0, duration], pieces=[piece])


def test_harmonic_term_matches_the_cycloid_and_its_derivatives():
    q0, dq, duration = 0.3, 1.7, 1.25
    traj = Trajectory.from_proto(_cycloid_message(q0, dq, duration), ["j"])
    t = np.linspace(0.0, duration, 57)
    w = 2.0 * np.pi / duration
    expected = [
        q0 + dq * (t / duration - np.sin(w * t) / (2.0 * np.pi)),
        dq / duration * (1.0 - np.cos(w * t)),
        dq / duration * w * np.sin(w * t),
        dq / duration * w**2 * np.cos(w * t),
    ]
    for derivative, exp in enumerate(expected):
        np.testing.assert_allclose(traj.evaluate(t, derivative)[:, 0], exp, rtol=0, atol=1e-12)


def test_piecewise_cubic_uses_local_time_and_pads_short_coefficient_lists():
    # piece 0 on [0, 1]: joint a = 1 + 2 tau^3, joint b = 5 (constant, one coefficient);
    # piece 1 on [1, 3]: joint a = 3 + 6 tau, joint b = 5 - tau^2.
    msg = pb.PiecewiseTrajectory(
        breakpoints=[0.0, 1.0, 3.0],
        pieces=[
            pb.Piece(joints=[pb.Polynomial(coefficients=[1, 0, 0, 2]),
                             pb.Polynomial(coefficients=[5])]),
            pb.Piece(joints=[pb.Polynomial(coefficients=[3, 6]),
                             pb.Polynomial(coefficients=[5, 0, -1])]),
        ])
    traj = Trajectory.from_proto(msg, ["a", "b"])
    assert traj.duration == 3.0 and traj.dof == 2
    t = np.array([0.5, 1.5, 2.5])
    q = traj.positions(t)
    np.testing.assert_allclose(q[:, 0], [1 + 2 * 0.125, 3 + 6 * 0.5, 3 + 6 * 1.5], atol=1e-15)
    np.testing.assert_allclose(q[:, 1], [5, 5 - 0.25, 5 - 2.25], atol=1e-15)
    np.testing.assert_allclose(traj.jerks([0.5])[0], [12.0, 0.0], atol=1e-15)


def test_outside_the_span_the_end_points_hold_with_zero_derivatives():
    traj = Trajectory.from_proto(_cycloid_message(0.0, 1.0, 2.0))
    before, after = traj.evaluate([-1.0], 0)[0, 0], traj.evaluate([5.0], 0)[0, 0]
    assert before == pytest.approx(0.0, abs=1e-15)
    assert after == pytest.approx(1.0, abs=1e-12)
    for derivative in (1, 2, 3):
        assert np.all(traj.evaluate([-1.0, 5.0], derivative) == 0.0)


def test_sample_times_start_at_zero_and_end_exactly_at_the_duration():
    traj = Trajectory.from_proto(_cycloid_message(0.0, 1.0, 1.001))
    times = traj.sample_times(0.004)
    assert times[0] == 0.0 and times[-1] == 1.001
    np.testing.assert_allclose(np.diff(times[:-1]), 0.004, atol=1e-12)
    assert 0.0 < times[-1] - times[-2] <= 0.004
    # A duration that is a whole number of periods gets no extra (near-duplicate) sample.
    exact = Trajectory.from_proto(_cycloid_message(0.0, 1.0, 1.0)).sample_times(0.004)
    assert len(exact) == 251 and exact[-1] == 1.0


def test_inconsistent_wire_data_is_refused():
    msg = pb.PiecewiseTrajectory(breakpoints=[0.0, 1.0, 2.0],
                                 pieces=[pb.Piece(joints=[pb.Polynomial(coefficients=[0])])])
    with pytest.raises(ValueError, match="breakpoints"):
        Trajectory.from_proto(msg)
    with pytest.raises(ValueError, match="no pieces"):
        Trajectory.from_proto(pb.PiecewiseTrajectory(breakpoints=[0.0]))


def test_the_client_package_imports_neither_solvers_nor_service():
    import subprocess
    import sys

    code = ("import sys, isochron_client, isochron_client.cli, isochron_client.plot, "
            "isochron_client.healthcheck; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('solvers', 'service')); "
            "assert not bad, bad")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
