"""CasADi minimum-time certificate: it bounds TOPPRA from below on the same path, grid and limits
(TOPPRA's profile is feasible for the certificate's problem, checked here independently), and
TOPPRA is within 1 % of it on seeded random 6-DOF problems."""

from __future__ import annotations

import numpy as np
import pytest

from solvers.methods import METHODS
from solvers.optimal.certificate import constant_accel_duration, solve_certificate
from solvers.optimal.path import build_path
from solvers.plan import run_method
from solvers.problem import Limits, Problem

METHOD = METHODS["toppra"]


def _random(seed, n=5, dof=6):
    rng = np.random.default_rng(100 + seed)
    lim = Limits(rng.uniform(1.0, 2.5, dof), rng.uniform(2.0, 6.0, dof), np.full(dof, np.inf))
    return Problem(tuple(f"j{i}" for i in range(dof)), rng.uniform(-1.5, 1.5, (n, dof)), lim)


def _diag(result, name):
    return next(d for d in result.diagnostics if d.name == name).values


def _joint_rates(problem, grid, b):
    """Independent evaluation: joint velocities at the grid points and accelerations at both
    ends of every interval for the profile b = sd^2 (constant sdd per interval)."""
    path = build_path(problem.positions)
    d1, d2 = path(grid, 1), path(grid, 2)
    u = np.diff(b) / (2 * np.diff(grid))
    vel = np.abs(d1 * np.sqrt(b)[:, None])
    acc_start = np.abs(d1[:-1] * u[:, None] + d2[:-1] * b[:-1, None])
    acc_end = np.abs(d1[1:] * u[:, None] + d2[1:] * b[1:, None])
    return vel, np.maximum(acc_start, acc_end)


@pytest.mark.parametrize("seed", range(5))
def test_certificate_never_above_toppra_and_toppra_within_one_percent(seed):
    problem = _random(seed)
    result = run_method(METHOD, problem.with_options({**METHOD.option_defaults(),
                                                      "certificate": 1}))
    assert result.ok, result.message
    toppra_T = result.trajectory.duration
    cert_T = _diag(result, "certificate_duration")[0]
    ratio = _diag(result, "toppra_to_certificate_ratio")[0]
    assert cert_T <= toppra_T * (1 + 1e-6)  # toppra (seidel) itself is feasible to ~1e-7
    assert toppra_T <= 1.01 * cert_T
    assert ratio == pytest.approx(toppra_T / cert_T, rel=1e-12)


def test_toppra_profile_is_feasible_for_the_certificate_problem_and_costs_its_duration():
    problem = _random(7)
    result = run_method(METHOD, problem.with_options({**METHOD.option_defaults(),
                                                      "certificate": 1}))
    grid = np.asarray(_diag(result, "grid"))
    sd = np.asarray(_diag(result, "path_velocity"))
    scale = np.asarray(_diag(result, "limit_scale"))
    vel, acc = _joint_rates(problem, grid, sd**2)
    assert np.all(vel <= problem.limits.max_velocity * scale[0] * (1 + 1e-6))
    assert np.all(acc <= problem.limits.max_acceleration * scale[1] * (1 + 1e-6))
    # like with like: the objective on TOPPRA's b is its trajectory's duration
    assert constant_accel_duration(grid, sd**2) == pytest.approx(result.trajectory.duration,
                                                                 rel=1e-12)


def test_certificate_solution_satisfies_its_constraints():
    problem = _random(8)
    path = build_path(problem.positions)
    grid = np.linspace(0.0, path.length, 121)
    grid = np.unique(np.concatenate([grid, path.knots]))
    cert = solve_certificate(path, grid, problem.limits.max_velocity,
                             problem.limits.max_acceleration)
    assert cert.success, cert.status
    vel, acc = _joint_rates(problem, grid, cert.b)
    assert np.all(vel <= problem.limits.max_velocity * (1 + 1e-6))
    assert np.all(acc <= problem.limits.max_acceleration * (1 + 1e-6))
    assert cert.b[0] == 0.0 and cert.b[-1] == 0.0
    assert np.isfinite(cert.duration) and cert.duration > 0


def test_certificate_is_off_by_default_and_runs_on_request():
    problem = _random(9, n=3)
    off = run_method(METHOD, problem.with_options(METHOD.option_defaults()))
    on = run_method(METHOD, problem.with_options({**METHOD.option_defaults(),
                                                  "certificate": 1}))
    assert not any(d.name.startswith("certificate") for d in off.diagnostics)
    assert any(d.name == "certificate_duration" for d in on.diagnostics)


def test_certificate_runs_on_a_grid_beyond_the_old_300_point_cap():
    problem = _random(11, n=3)
    result = METHOD.solve(problem.with_options({**METHOD.option_defaults(),
                                                "grid_points": 400, "certificate": 1}))
    assert _diag(result, "grid_point_count")[0] == 400
    ratio = _diag(result, "toppra_to_certificate_ratio")[0]
    assert 1.0 - 1e-6 <= ratio <= 1.01


def test_certificate_says_why_it_did_not_run_when_the_deadline_leaves_no_time():
    from dataclasses import replace

    from solvers.optimal.toppra_method import CERTIFICATE_MIN_TIME
    from solvers.problem import Deadline

    class AlmostOver(Deadline):  # not expired yet, but less time left than a solve needs
        def remaining(self):
            return CERTIFICATE_MIN_TIME / 2

    problem = _random(12, n=3).with_options({**METHOD.option_defaults(), "certificate": 1})
    result = METHOD.solve(replace(problem, deadline=AlmostOver()))
    note = next(d for d in result.diagnostics if d.name == "certificate")
    assert "not run" in note.text and "deadline" in note.text
    assert not any(d.name == "certificate_duration" for d in result.diagnostics)


def test_certificate_stops_within_the_time_the_deadline_leaves():
    from dataclasses import replace

    from solvers.problem import Deadline

    problem = _random(13, n=6).with_options({**METHOD.option_defaults(), "certificate": 1,
                                             "grid_points": 3000})
    result = METHOD.solve(replace(problem, deadline=Deadline.after(1.5)))
    spent = _diag(result, "certificate_solve_time")[0]
    assert spent < 1.5


def test_certificate_runs_inside_a_cartesian_request_when_asked():
    from dataclasses import replace

    problem = replace(_random(10, n=3), cartesian=object())  # any Cartesian context
    auto = METHOD.solve(problem.with_options(METHOD.option_defaults()))
    asked = METHOD.solve(problem.with_options({**METHOD.option_defaults(), "certificate": 1}))
    assert not any(d.name == "certificate_duration" for d in auto.diagnostics)
    assert any(d.name == "certificate_duration" for d in asked.diagnostics)


class _StraightLine:
    """q(s) = q0 + s d, |d| = 1: a path with q'' = 0 (callable like a SplinePath)."""

    def __init__(self, q0, q1):
        self.q0 = np.asarray(q0, float)
        self.length = float(np.linalg.norm(np.subtract(q1, q0)))
        self.d = (np.asarray(q1, float) - self.q0) / self.length

    def __call__(self, s, order=0):
        s = np.atleast_1d(np.asarray(s, float))
        if order == 0:
            return self.q0 + s[:, None] * self.d
        return np.tile(self.d if order == 1 else 0.0 * self.d, (len(s), 1))


@pytest.mark.parametrize("q1", [[2.0, -1.0, 0.5], [0.2, 0.1, -0.05]])
def test_certificate_on_a_straight_line_equals_the_eq13_trapezoid_time(q1):
    vmax, amax = np.array([1.0, 0.8, 2.0]), np.array([2.0, 3.0, 1.0])
    line = _StraightLine([0.0, 0.0, 0.0], q1)
    L, d = line.length, np.abs(line.d)
    V, A = np.min(vmax / d), np.min(amax / d)  # path-speed and path-acceleration limits
    ramp = min(V * V / (2 * A), L / 2)  # where the profile switches: keep it on the grid
    grid = np.unique(np.concatenate([np.linspace(0, L, 61), [ramp, L - ramp]]))
    cert = solve_certificate(line, grid, vmax, amax)
    expected = L / V + V / A if L >= V * V / A else 2 * np.sqrt(L / A)  # lecture eq. 13
    assert cert.success
    assert cert.duration == pytest.approx(expected, rel=1e-6)
