"""Benchmark of the lecture's joint-space interpolants (§4) and of Trajectory evaluation.

Measures, in one run, 6 joints, seeded random waypoints:

- per method, the time of ``METHOD.solve`` for 8, 64 and 512 waypoints (derived times,
  coordinated; ``cubic_given_velocities`` fed the heuristic velocities) and its ratio to
  ``linear``; plus the central checks of the trajectory alone (``checks.check_limits``,
  the exact limit check, and ``checks.continuity``; a Plan checks its methods together,
  ``checks.check_many``) for the same problem, reported separately;
- the motion types (axis by axis, simultaneous, coordinated) of ``trapezoid`` at 64 points;
- Trajectory evaluation throughput (joint-samples/s) at 1 kHz over a 60 s trajectory, for a
  piecewise cubic (cubic_spline) and a harmonic one (sinusoidal): position only, and
  position + velocity + acceleration;
- ``plan_time``: the whole in-process Plan (every method a default Plan runs) at 6 joints x
  8 waypoints (15 seeded problems) and x 512 waypoints (3), cold (toppra's memos emptied
  before each), beside one direct toppra call on the same 8 waypoints and default grid, for
  this tree and a baseline commit (:data:`BASELINE`, a ``git archive`` of it), each in a
  fresh subprocess, alternating for three rounds; CPU time (what the shared machine's other
  load does not inflate; numpy's BLAS limited to one thread in both) and wall time, medians.

Run: ``python -m bench.bench_interpolants`` (``--quick`` for a smoke run, ``--baseline
COMMIT``); writes ``bench/results/interpolants.json``.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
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
REPO = Path(__file__).resolve().parent.parent
#: the tree before the vectorised checks, the own toppra driver and the byte-built responses
BASELINE = "e784c2c"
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


#: one tree's Plan times, run as ``python -c`` in that tree (it must not import this file)
_PLAN_TIMES = r"""
import json, statistics, sys, time
import numpy as np
from solvers.optimal import toppra_method
from solvers.optimal.path import build_path, make_grid
from solvers.plan import plan
from solvers.problem import Limits, Problem
from solvers.optimal.toppra_timing import forget_timings

def cold():
    forget_timings()
    getattr(toppra_method, "_PREPARED", {}).clear()

ask = json.loads(sys.argv[1])
LIM = Limits(*(np.array(v, dtype=float) for v in ask["limits"]))
names = tuple(f"j{i}" for i in range(len(ask["limits"][0])))

def problem(n, seed):  # the waypoints of bench_optimal's problems, with its limits
    return Problem(names, np.random.default_rng(seed).uniform(-1.5, 1.5, (n, len(names))), LIM)

def clock(fn):
    cold()
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu

seeds_8, seeds_512 = ask["seeds_8"], ask["seeds_512"]
plan(problem(8, 99))
runs = {"plan_8": [], "direct_toppra_8": [], "plan_512": []}
for seed in range(seeds_8):
    p = problem(8, seed)
    path = build_path(p.positions)
    grid = make_grid(path, max_error=5e-3, max_step=0.2, min_points=100)
    tpath = toppra_method.toppra_path(path)
    runs["direct_toppra_8"].append(clock(lambda: toppra_method.run_toppra(
        tpath, grid, LIM.max_velocity, LIM.max_acceleration, 0.0, 0.0)))
    runs["plan_8"].append(clock(lambda: plan(p)))
for seed in range(seeds_512):
    p = problem(512, seed)
    runs["plan_512"].append(clock(lambda: plan(p)))
print(json.dumps({k: {"wall_s": statistics.median(w for w, _ in v),
                      "cpu_s": statistics.median(c for _, c in v)} for k, v in runs.items()}))
"""


def _tree_plan_times(root: Path, seeds_8: int, seeds_512: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root), "OPENBLAS_NUM_THREADS": "1"}
    ask = {"limits": [[2.0, 2.0, 2.5, 3.0, 3.0, 3.5], [4.0, 4.0, 5.0, 8.0, 8.0, 10.0],
                      [20.0, 20.0, 25.0, 40.0, 40.0, 50.0]],
           "seeds_8": seeds_8, "seeds_512": seeds_512}
    out = subprocess.run([sys.executable, "-c", _PLAN_TIMES, json.dumps(ask)],
                         cwd=root, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_plan_time(baseline: str, rounds: int = 3, seeds_8: int = 15,
                    seeds_512: int = 3) -> dict:
    """Whole-Plan times of this tree and of ``baseline``, alternating; each figure the
    median over the rounds of the per-round medians, each ratio the median of the per-round
    ratios (the machine's load changes between rounds)."""
    per_round = []
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", baseline],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        for _ in range(rounds):
            per_round.append({"baseline": _tree_plan_times(Path(tmp), seeds_8, seeds_512),
                              "this": _tree_plan_times(REPO, seeds_8, seeds_512)})
    out: dict = {"baseline_commit": baseline, "rounds": rounds, "per_round": per_round,
                 "request": "6 joints, every method of a default Plan, cold; 8 waypoints: "
                            f"{seeds_8} seeded problems, 512: {seeds_512}"}
    for side in ("this", "baseline"):
        out[side] = {k: {c: statistics.median(r[side][k][c] for r in per_round)
                         for c in ("wall_s", "cpu_s")} for k in per_round[0][side]}
        for c in ("wall_s", "cpu_s"):
            out[side][f"plan_8_over_direct_toppra_{c[:-2]}"] = statistics.median(
                r[side]["plan_8"][c] / r[side]["direct_toppra_8"][c] for r in per_round)
    for key in ("plan_8", "plan_512"):
        for c in ("wall_s", "cpu_s"):
            out[f"this_over_baseline_{key}_{c[:-2]}"] = statistics.median(
                r["this"][key][c] / r["baseline"][key][c] for r in per_round)
    this = out["this"]
    print(f"Plan 6x8 every method: {1e3 * this['plan_8']['cpu_s']:.1f} ms CPU "
          f"({1e3 * this['plan_8']['wall_s']:.1f} wall), x"
          f"{this['plan_8_over_direct_toppra_cpu']:.2f} the direct toppra call, x"
          f"{out['this_over_baseline_plan_8_cpu']:.3f} the baseline; 6x512 "
          f"{1e3 * this['plan_512']['cpu_s']:.0f} ms CPU "
          f"({1e3 * this['plan_512']['wall_s']:.0f} wall), x"
          f"{out['this_over_baseline_plan_512_cpu']:.3f} the baseline", flush=True)
    return out


def main(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    baseline = argv[argv.index("--baseline") + 1] if "--baseline" in argv else BASELINE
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
        "plan_time": bench_plan_time(baseline, 1 if quick else 3, 3 if quick else 15,
                                     1 if quick else 3),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    if not quick:
        RESULTS.write_text(json.dumps(out, indent=2))
        print(f"wrote {RESULTS}")
    return out


if __name__ == "__main__":
    main()
