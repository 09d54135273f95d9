"""Benchmark of the lecture's joint-space interpolants (§4) and of Trajectory evaluation.

Measures, in one run, 6 joints, seeded random waypoints:

- per method, the time of ``METHOD.solve`` for 8, 64 and 512 waypoints (derived times,
  coordinated; ``cubic_given_velocities`` fed the heuristic velocities) and its ratio to
  ``linear``; plus the central checks of ``solvers.plan.run_method`` (dense limit check,
  continuity, passes-through) for the same problem, reported separately;
- the motion types (axis by axis, simultaneous, coordinated) of ``trapezoid`` at 64 points;
- Trajectory evaluation throughput (joint-samples/s) at 1 kHz over a 60 s trajectory, for a
  piecewise cubic (cubic_spline) and a harmonic one (sinusoidal): position only, and
  position + velocity + acceleration.

Run: ``python -m bench.bench_interpolants`` (``--quick`` for a smoke run); writes
``bench/results/interpolants.json``.
"""

from __future__ import annotations

import json
import platform
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from solvers import checks
from solvers.interpolants.cubic_heuristic import heuristic_velocities
from solvers.methods import METHODS
from solvers.problem import Limits, MotionType, Problem
from solvers.timing import waypoint_times

RESULTS = Path(__file__).parent / "results" / "interpolants.json"
NAMES = ["linear", "cubic_heuristic", "cubic_spline", "cubic_given_velocities", "trapezoid",
         "parabolic_blend", "sinusoidal"]


def make_problem(n: int, seed: int = 0, **kw) -> Problem:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, (n, 6))
    lim = Limits(np.array([2.0, 2.0, 2.5, 3.0, 3.0, 3.5]),
                 np.array([4.0, 4.0, 5.0, 8.0, 8.0, 10.0]), np.full(6, np.inf))
    return Problem(tuple(f"j{i}" for i in range(6)), q, lim, **kw)


def with_velocities(p: Problem) -> Problem:
    t = waypoint_times(p)
    return replace(p, velocities=heuristic_velocities(t, p.positions, np.zeros(6), np.zeros(6)))


def median_time(fn, budget: float = 0.5, max_repeats: int = 50) -> tuple[float, int]:
    median, n, _ = timed(fn, budget, max_repeats)
    return median, n


def timed(fn, budget: float = 0.5, max_repeats: int = 50) -> tuple[float, int, float]:
    """(median, repeats, best) wall time of ``fn`` over a time budget (>= 3 runs)."""
    times: list[float] = []
    spent = 0.0
    while len(times) < max_repeats and (spent < budget or len(times) < 3):
        start = time.perf_counter()
        fn()
        dt = time.perf_counter() - start
        times.append(dt)
        spent += dt
    return statistics.median(times), len(times), min(times)


def bench_solve(sizes: tuple[int, ...], budget: float) -> list[dict]:
    rows = []
    for n in sizes:
        base = make_problem(n)
        lin = None
        for name in NAMES:
            method = METHODS[name]
            p = with_velocities(base) if name == "cubic_given_velocities" else base
            p = replace(p, options=method.option_defaults())
            solve_s, reps = median_time(lambda m=method, p=p: m.solve(p), budget)
            sol = method.solve(p)
            traj = sol.trajectory
            start = time.perf_counter()
            checks.check_limits(traj, p.limits, p.start_velocity, p.end_velocity)
            cont = checks.continuity(traj)
            checks_s = time.perf_counter() - start
            if name == "linear":
                lin = solve_s
            rows.append({
                "method": name, "waypoints": n, "joints": 6, "solve_s": solve_s,
                "repeats": reps, "ratio_to_linear": solve_s / lin if lin else None,
                "pieces": traj.pieces, "duration_s": traj.duration, "continuity": cont,
                "central_checks_s": checks_s,
            })
            print(f"{name:24s} n={n:4d} solve {solve_s * 1e3:9.3f} ms (x{solve_s / lin:6.1f} "
                  f"linear)  checks {checks_s * 1e3:9.1f} ms  pieces {traj.pieces}", flush=True)
    return rows


def bench_motion_types(n: int, budget: float) -> list[dict]:
    rows = []
    method = METHODS["trapezoid"]
    for motion in MotionType:
        p = make_problem(n, motion=motion)
        s, reps = median_time(lambda p=p: method.solve(p), budget)
        traj = method.solve(p).trajectory
        rows.append({"motion": motion.value, "waypoints": n, "solve_s": s, "repeats": reps,
                     "duration_s": traj.duration, "pieces": traj.pieces})
        print(f"trapezoid {motion.value:14s} n={n} solve {s * 1e3:8.3f} ms  duration "
              f"{traj.duration:8.2f} s", flush=True)
    return rows


def bench_evaluation(budget: float) -> list[dict]:
    rows = []
    for name in ("cubic_spline", "sinusoidal"):
        p = make_problem(64, seed=1)
        t = np.linspace(0.0, 60.0, 64)  # a 60 s trajectory through 64 waypoints
        p = replace(p, times=t, options=METHODS[name].option_defaults())
        traj = METHODS[name].solve(p).trajectory
        samples = traj.sample_times(1e-3)
        js = len(samples) * traj.dof
        s_pos, _, best_pos = timed(lambda tr=traj, s=samples: tr.evaluate(s, 0), budget, 20)
        s_all, _, best_all = timed(
            lambda tr=traj, s=samples: [tr.evaluate(s, d) for d in (0, 1, 2)], budget, 20)
        rows.append({"method": name, "duration_s": traj.duration, "pieces": traj.pieces,
                     "samples": len(samples), "joints": traj.dof,
                     "position_s": s_pos, "position_joint_samples_per_s": js / s_pos,
                     "pos_vel_acc_s": s_all, "pos_vel_acc_joint_samples_per_s": 3 * js / s_all,
                     "best_position_joint_samples_per_s": js / best_pos,
                     "best_pos_vel_acc_joint_samples_per_s": 3 * js / best_all})
        print(f"evaluate {name:14s} {len(samples)} samples x {traj.dof}: position "
              f"{js / s_pos / 1e6:6.1f} M joint-samples/s, pos+vel+acc "
              f"{3 * js / s_all / 1e6:6.1f} M/s (median; best {js / best_pos / 1e6:.1f} / "
              f"{3 * js / best_all / 1e6:.1f})", flush=True)
    return rows


def main(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    budget = 0.05 if quick else 0.5
    sizes = (8, 64) if quick else (8, 64, 512)
    out = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "note": "median wall time of METHOD.solve; central_checks_s is one run of "
                "checks.check_limits + checks.continuity on the result (not part of solve); "
                "the machine is shared, so evaluation throughput also gives the best run",
        "solve": bench_solve(sizes, budget),
        "motion_types": bench_motion_types(64, budget),
        "evaluation": bench_evaluation(budget),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    if not quick:
        RESULTS.write_text(json.dumps(out, indent=2))
        print(f"wrote {RESULTS}")
    return out


if __name__ == "__main__":
    main()
