"""Benchmark of the optimal alternatives (textbook §6): TOPPRA, the CasADi certificate, Ruckig.

6 joints, 8 seeded random waypoints. Measures, in one run:

- TOPPRA at 100, 200 and 1000 grid points: one direct toppra call, and the whole ``toppra``
  method (grid, solve, limit tightening re-solves, exact composition), certificate off; and
  one direct call at 4000 points as the reference for the discretisation effect;
- the certificate (CasADi / IPOPT) at the same grid counts, with TOPPRA's ratio to it;
- Ruckig per segment (one ``calculate``) and per chain (the ``ruckig`` method, with the
  stop-at-waypoints rule so that no TOPPRA solve is included, and with the default TOPPRA
  pass-through velocities and accelerations);
- the durations of every registered method side by side (``solvers.plan.plan``);
- ``plan_time``: the whole in-process Plan (every registered method, default options) at
  6 joints x 8 waypoints (median of 15, each on other seeded waypoints) and x 512 waypoints
  (median of 3), beside one direct toppra call on the same 8 waypoints and default grid,
  for this tree and for a baseline commit (``git archive`` of it into a temporary
  directory, each in a fresh subprocess, alternating for three rounds), so the ratios come
  from one run.

- ``topp_jerk``: next to toppra on 50 seeded problems (dense check, distance from toppra's
  path, duration ratios, solve wall and CPU times; after them a 4x finer reference on 10 of
  them, so that its larger problems do not push the timed ones' NLPs out of their cache), and
  its solve time against the baseline commit, each tree in fresh processes, alternating.

Every measurement is cold: the toppra timing memo (:func:`toppra_timing.time_path`, which
lets ruckig reuse toppra's timing within one Plan) is cleared before each repetition.

Run: ``python -m bench.bench_optimal [--baseline COMMIT]`` (default :data:`BASELINE`, ``''``
for none; both comparisons use it); writes ``bench/results/optimal.json``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from solvers.methods import METHODS
from solvers.optimal import ruckig_method, toppra_method
from solvers.optimal.certificate import solve_certificate
from solvers.optimal.path import build_path, make_grid
from solvers.plan import plan
from solvers.problem import Limits, Problem

RESULTS = Path(__file__).parent / "results" / "optimal.json"
REPO = Path(__file__).resolve().parent.parent
#: the commit every benchmark compares to (bench_interpolants too): the one before
#: topp_jerk's speed-up (issue 12)
BASELINE = "e784c2c"


def _cold() -> None:
    """Forget toppra's remembered timings."""
    from solvers.optimal.toppra_timing import forget_timings

    forget_timings()


def make_problem(seed: int = 0) -> Problem:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.5, 1.5, (8, 6))
    lim = Limits(np.array([2.0, 2.0, 2.5, 3.0, 3.0, 3.5]),
                 np.array([4.0, 4.0, 5.0, 8.0, 8.0, 10.0]),
                 np.array([20.0, 20.0, 25.0, 40.0, 40.0, 50.0]))
    return Problem(tuple(f"j{i}" for i in range(6)), q, lim)


def _median_time(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def bench_toppra(problem: Problem) -> list[dict]:
    path = build_path(problem.positions)
    tpath = toppra_method.toppra_path(path)
    lim = problem.limits
    rows = []
    for n in (100, 200, 1000):
        grid = make_grid(path, points=n)
        repeats = 20 if n <= 200 else 5
        t_direct, _ = _median_time(lambda g=grid: toppra_method.run_toppra(
            tpath, g, lim.max_velocity, lim.max_acceleration, 0.0, 0.0), repeats)
        sub = problem.with_options({"grid_points": n, "certificate": 0, "doubling_check": 0})
        t_method, sol = _median_time(lambda s=sub: (_cold(), toppra_method.solve(s))[1], repeats)
        scale = next(d for d in sol.diagnostics if d.name == "limit_scale").array()
        t_cert, cert = _median_time(lambda g=grid, s=scale: solve_certificate(
            path, g, lim.max_velocity * s[0], lim.max_acceleration * s[1]), 3 if n <= 200 else 1)
        rows.append({
            "grid_points": n,
            "toppra_direct_call_s": t_direct,
            "toppra_method_s": t_method,
            "toppra_duration_s": sol.trajectory.duration,
            "min_limit_scale": float(scale.min()),
            "certificate_s": t_cert,
            "certificate_duration_s": cert.duration,
            "certificate_status": cert.status,
            "toppra_to_certificate_ratio": sol.trajectory.duration / cert.duration,
        })
    # reference for the discretisation effect: a 4000-point grid (no certificate)
    grid = make_grid(path, points=4000)
    t_ref, (sd_ref, _) = _median_time(lambda: toppra_method.run_toppra(
        tpath, grid, lim.max_velocity, lim.max_acceleration, 0.0, 0.0), 1)
    ref = float(np.sum(2.0 * np.diff(grid) / (sd_ref[:-1] + sd_ref[1:])))
    for row in rows:
        row["duration_over_4000_point_duration"] = row["toppra_duration_s"] / ref
    rows.append({"grid_points": 4000, "toppra_direct_call_s": t_ref,
                 "toppra_direct_duration_s": ref})
    return rows


def bench_ruckig(problem: Problem) -> dict:
    q, lim = problem.positions, problem.limits
    seg_times = []
    for _ in range(50):
        for i in range(len(q) - 1):
            start = time.perf_counter()
            ruckig_method.ruckig_segment(q[i], np.zeros(6), q[i + 1], np.zeros(6),
                                         lim.max_velocity, lim.max_acceleration, lim.max_jerk)
            seg_times.append(time.perf_counter() - start)
    stop = problem.with_options({"pass_through": 2})
    t_stop, sol_stop = _median_time(lambda: (_cold(), ruckig_method.solve(stop))[1], 10)
    default = problem.with_options({"pass_through": 0})
    t_default, sol_default = _median_time(lambda: (_cold(), ruckig_method.solve(default))[1],
                                          10)

    def diag(sol, name):
        return next(d for d in sol.diagnostics if d.name == name).values

    return {
        "segment_calculate_median_s": statistics.median(seg_times),
        "segment_calculate_p99_s": float(np.percentile(seg_times, 99)),
        "segment_calculate_max_s": max(seg_times),
        "chain_stop_at_waypoints_s": t_stop,
        "chain_stop_duration_s": sol_stop.trajectory.duration,
        "chain_toppra_pass_through_s": t_default,
        "chain_toppra_pass_through_ruckig_part_s": diag(sol_default, "ruckig_chain_time")[0],
        "chain_toppra_pass_through_duration_s": sol_default.trajectory.duration,
        "deviation_from_polyline_rad": diag(sol_default, "deviation_from_polyline")[0],
        "deviation_from_spline_path_rad": diag(sol_default, "deviation_from_spline_path")[0],
    }


#: run in a fresh interpreter with the tree under test first on sys.path; prints one JSON line
_TIME_PLAN = r"""
import json, statistics, sys, time
import numpy as np
from solvers.optimal import toppra_method
from solvers.optimal.path import build_path, make_grid
from solvers.plan import plan
from solvers.problem import Limits, Problem

try:  # the timing memo (absent in older trees)
    from solvers.optimal.toppra_timing import forget_timings as cold
except ImportError:
    def cold():
        pass

LIM = Limits(np.array([2.0, 2.0, 2.5, 3.0, 3.0, 3.5]), np.array([4.0, 4.0, 5.0, 8.0, 8.0, 10.0]),
             np.array([20.0, 20.0, 25.0, 40.0, 40.0, 50.0]))

def problem(n, seed):
    q = np.random.default_rng(seed).uniform(-1.5, 1.5, (n, 6))
    return Problem(tuple(f"j{i}" for i in range(6)), q, LIM)

def timed(fn):
    cold()
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out

plan(problem(8, 99))  # imports, first calls
out = {"plan_8": [], "direct_toppra_8": [], "plan_512": [], "methods_8": {}}
for seed in range(15):
    p = problem(8, seed)
    path = build_path(p.positions)
    grid = make_grid(path, max_error=5e-3, max_step=0.2, min_points=100)
    tpath = toppra_method.toppra_path(path)
    out["direct_toppra_8"].append(timed(lambda: toppra_method.run_toppra(
        tpath, grid, LIM.max_velocity, LIM.max_acceleration, 0.0, 0.0))[0])
    t, results = timed(lambda: plan(p))
    out["plan_8"].append(t)
    for r in results:
        out["methods_8"].setdefault(r.method, []).append(r.solve_time)
each_512 = []
for seed in range(3):
    p = problem(512, seed)
    t, results = timed(lambda: plan(p))
    out["plan_512"].append(t)
    each_512.append({"plan_s": t, **{r.method: r.solve_time for r in results}})
summary = {k: statistics.median(v) for k, v in out.items() if k != "methods_8"}
summary["plan_512_each_seed"] = each_512
summary["methods_8_median_solve_s"] = {m: statistics.median(v)
                                        for m, v in out["methods_8"].items()}
summary["statuses_512"] = {r.method: r.status for r in results}
print(json.dumps(summary))
"""


def _run_in(root: Path, script: str, *args: str) -> dict:
    """The JSON line ``script`` prints, run in a fresh interpreter in the tree ``root``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", script, *args], env=env, cwd=str(root),
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _alternate(baseline: str | None, rounds: int, measure) -> list[dict]:
    """Per round {"before": measure(baseline tree), "after": measure(this tree)}, the
    baseline (``git archive`` of it) first in every round; without a baseline only "after"."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        if baseline:
            archive = subprocess.run(["git", "-C", str(REPO), "archive", baseline],
                                     capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        for _ in range(rounds):
            row = {"before": measure(Path(tmp))} if baseline else {}
            row["after"] = measure(REPO)
            out.append(row)
    return out


def _time_plan(root: Path) -> dict:
    return _run_in(root, _TIME_PLAN)


def plan_time(baseline: str | None = BASELINE, rounds: int = 3) -> dict:
    """Whole-Plan times of this tree and of ``baseline``, alternating (before, after) for
    ``rounds`` rounds; each figure is the median over the rounds of the per-round medians,
    and each ratio the median of the per-round ratios (the machine's load changes)."""
    out: dict = {"baseline_commit": baseline, "rounds": rounds,
                 "per_round": _alternate(baseline, rounds, _time_plan)}
    sides = ["before", "after"] if baseline else ["after"]
    for side in sides:
        runs = [r[side] for r in out["per_round"]]
        out[side] = {k: statistics.median(r[k] for r in runs)
                     for k in ("plan_8", "direct_toppra_8", "plan_512")}
        out[side]["methods_8_median_solve_s"] = {
            m: statistics.median(r["methods_8_median_solve_s"][m] for r in runs)
            for m in runs[0]["methods_8_median_solve_s"]}
        out[side]["statuses_512"] = runs[-1]["statuses_512"]
        out[side]["plan_512_each_seed_last_round"] = runs[-1].get("plan_512_each_seed")
        out[f"{side}_plan_8_over_direct_toppra"] = statistics.median(
            r["plan_8"] / r["direct_toppra_8"] for r in runs)
    if baseline:
        for key in ("plan_8", "plan_512"):
            out[f"after_over_before_{key}"] = statistics.median(
                r["after"][key] / r["before"][key] for r in out["per_round"])
    return out


#: run in a fresh interpreter with the tree under test first on sys.path; prints one JSON line:
#: per seed the CPU and wall time of one topp_jerk solve and of one toppra solve
_TIME_TOPP_JERK = r"""
import json, sys, time
import numpy as np
import solvers
from solvers.methods import METHODS
from solvers.problem import Limits, Problem

LIM = Limits(np.array([2.0, 2.0, 2.5, 3.0, 3.0, 3.5]), np.array([4.0, 4.0, 5.0, 8.0, 8.0, 10.0]),
             np.array([20.0, 20.0, 25.0, 40.0, 40.0, 50.0]))

def problem(seed):
    q = np.random.default_rng(seed).uniform(-1.5, 1.5, (8, 6))
    return Problem(tuple(f"j{i}" for i in range(6)), q, LIM)

jerk, tp = METHODS["topp_jerk"], METHODS["toppra"]
j_opts = jerk.option_defaults()
tp_opts = {**tp.option_defaults(), "certificate": 0, "doubling_check": 0}
jerk.solve(problem(99).with_options(j_opts))  # imports, first calls
out = {"module": solvers.__file__, "cpu": [], "wall": [], "toppra_cpu": [], "toppra_wall": []}
for seed in range(int(sys.argv[1])):
    for m, opts, key in ((tp, tp_opts, "toppra_"), (jerk, j_opts, "")):
        p = problem(seed).with_options(opts)
        c, w = time.process_time(), time.perf_counter()
        m.solve(p)
        out[key + "cpu"].append(time.process_time() - c)
        out[key + "wall"].append(time.perf_counter() - w)
print(json.dumps(out))
"""


def _time_topp_jerk(root: Path, seeds: int) -> dict:
    res = _run_in(root, _TIME_TOPP_JERK, str(seeds))
    if not res["module"].startswith(str(root)):
        raise RuntimeError(f"timed {res['module']}, not the tree in {root}")
    return res


def topp_jerk_vs_baseline(baseline: str | None = BASELINE, rounds: int = 3,
                          seeds: int = 12) -> dict:
    """topp_jerk's solve times (CPU and wall, median over ``seeds`` seeded problems, each in
    a fresh process: NLP builds included) for this tree and ``baseline``, alternating for
    ``rounds``, beside toppra's in the same processes; each ratio is the median of the
    per-round ratios of medians."""
    med = statistics.median
    per_round = _alternate(baseline, rounds, lambda root: _time_topp_jerk(root, seeds))
    out: dict = {"baseline_commit": baseline, "rounds": rounds, "seeds": seeds,
                 "per_round": [{side: {k: med(v) for k, v in r.items() if k != "module"}
                                for side, r in row.items()} for row in per_round]}
    rounds_ = out["per_round"]
    for side in ("before", "after") if baseline else ("after",):
        out[side] = {k: med(r[side][k] for r in rounds_) for k in rounds_[0][side]}
        out[f"{side}_cpu_over_toppra"] = med(r[side]["cpu"] / r[side]["toppra_cpu"]
                                              for r in rounds_)
    if baseline:
        for key in ("cpu", "wall"):
            out[f"after_over_before_{key}"] = med(r["after"][key] / r["before"][key]
                                                  for r in rounds_)
    return out


def bench_plan(problem: Problem) -> list[dict]:
    rows = []
    _cold()
    for r in plan(problem, list(METHODS)):
        rows.append({
            "method": r.method,
            "status": r.status,
            "reason": r.reason,
            "duration_s": None if r.trajectory is None else r.trajectory.duration,
            "limits_ok": r.limits_ok,
            "limits_exceeded": sorted({kind for c in r.joint_checks
                                       for kind in ("velocity", "acceleration", "jerk")
                                       if not getattr(c, kind).ok}),
            "continuity": r.continuity,
            "passes_through_waypoints": r.passes_through_waypoints,
            "solve_time_s": r.solve_time,
        })
    return rows


def _cpu_timed(method):
    """``method`` whose solve also records its CPU time (s) in the list ``.cpu``."""
    from dataclasses import replace  # noqa: PLC0415

    cpu: list[float] = []

    def solve(problem):
        start = time.process_time()
        try:
            return method.solve(problem)
        finally:
            cpu.append(time.process_time() - start)

    timed = replace(method, solve=solve)
    object.__setattr__(timed, "cpu", cpu)
    return timed


def bench_topp_jerk(seeds: int = 50, reference_seeds: int = 10) -> dict:
    """topp_jerk next to toppra on ``seeds`` seeded problems (same run, alternating): the dense
    check, the distance of its samples from toppra's path (projection onto a toppra
    SplineInterpolator built from the waypoints), the duration over toppra's, the solve times;
    then, for the first ``reference_seeds``, a reference solve on a 4x finer grid."""
    import toppra  # noqa: PLC0415 (only this benchmark part needs it directly)
    from scipy.spatial import cKDTree  # noqa: PLC0415

    from solvers.plan import run_method  # noqa: PLC0415

    jerk, tp = _cpu_timed(METHODS["topp_jerk"]), _cpu_timed(METHODS["toppra"])
    tp_opts = {**tp.option_defaults(), "certificate": 0, "doubling_check": 0}
    rows = []
    for seed in range(seeds):
        problem = make_problem(seed)
        r_tp = run_method(tp, problem.with_options(tp_opts))
        r_j = run_method(jerk, problem.with_options(jerk.option_defaults()))
        row = {"seed": seed, "status": r_j.status, "reason": r_j.reason,
               "toppra_solve_s": r_tp.solve_time, "topp_jerk_solve_s": r_j.solve_time,
               "toppra_solve_cpu_s": tp.cpu[-1], "topp_jerk_solve_cpu_s": jerk.cpu[-1],
               "toppra_duration_s": r_tp.trajectory.duration}
        if r_j.ok:
            diag = {d.name: d for d in r_j.diagnostics}
            q = problem.positions
            ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
            path = toppra.SplineInterpolator(ss, q, bc_type="clamped")
            traj = r_j.trajectory
            pts = traj.evaluate(np.linspace(0.0, traj.duration, 4000))
            s_tab = np.linspace(0.0, ss[-1], 40001)
            _, idx = cKDTree(path(s_tab)).query(pts)
            s = s_tab[idx]
            for _ in range(8):  # Newton on (q(s) - p) . q'(s) = 0
                d = path(s) - pts
                f = np.sum(d * path(s, 1), axis=1)
                df = np.sum(path(s, 1) ** 2, axis=1) + np.sum(d * path(s, 2), axis=1)
                s = np.clip(s - f / np.where(df != 0.0, df, 1.0), 0.0, ss[-1])
            row.update({
                "topp_jerk_duration_s": traj.duration,
                "duration_over_toppra": traj.duration / r_tp.trajectory.duration,
                "limits_ok": r_j.limits_ok,
                "limits_exceeded": sorted({kind for c in r_j.joint_checks
                                           for kind in ("velocity", "acceleration", "jerk")
                                           if not getattr(c, kind).ok}),
                "continuity": r_j.continuity,
                "max_distance_from_toppra_path_rad": float(np.max(np.linalg.norm(
                    path(s) - pts, axis=1))),
                "grid_points": int(diag["grid_point_count"].values[0]),
                "ipopt_iterations": int(diag["ipopt_iterations"].values[0]),
                "jerk_binding_fraction": float(diag["jerk_binding_fraction"].values[0]),
            })
        rows.append(row)
    for row in rows[:reference_seeds]:  # after the timed solves: other grid sizes, other NLPs
        if row["status"] != "OK":
            continue
        ref = run_method(jerk, make_problem(row["seed"]).with_options(
            {**jerk.option_defaults(), "grid_points": 4 * row["grid_points"], "time_cap": 60.0}))
        row["reference_4x_duration_s"] = ref.trajectory.duration if ref.ok else None
        row["duration_over_4x_reference"] = (row["topp_jerk_duration_s"]
                                             / ref.trajectory.duration if ref.ok else None)
        row["reference_4x_solve_s"] = ref.solve_time
    ok = [r for r in rows if r["status"] == "OK"]
    refs = [r["duration_over_4x_reference"] for r in ok
            if r.get("duration_over_4x_reference") is not None]
    t_j = [r["topp_jerk_solve_s"] for r in rows]
    t_tp = [r["toppra_solve_s"] for r in rows]
    c_j = [r["topp_jerk_solve_cpu_s"] for r in rows]
    c_tp = [r["toppra_solve_cpu_s"] for r in rows]
    summary = {
        "seeds": seeds, "ok": len(ok),
        "limit_violations": sum(1 for r in ok if not r["limits_ok"]),
        "max_distance_from_toppra_path_rad": max(r["max_distance_from_toppra_path_rad"]
                                                 for r in ok) if ok else None,
        "min_duration_over_toppra": min(r["duration_over_toppra"] for r in ok) if ok else None,
        "median_duration_over_toppra": statistics.median(r["duration_over_toppra"] for r in ok)
        if ok else None,
        "max_duration_over_4x_reference": max(refs) if refs else None,
        "reference_seeds": len(refs),
        "topp_jerk_solve_median_s": statistics.median(t_j),
        "topp_jerk_solve_max_s": max(t_j),
        "toppra_solve_median_s": statistics.median(t_tp),
        "solve_time_ratio_of_medians": statistics.median(t_j) / statistics.median(t_tp),
        "topp_jerk_solve_cpu_median_s": statistics.median(c_j),
        "topp_jerk_solve_cpu_max_s": max(c_j),
        "toppra_solve_cpu_median_s": statistics.median(c_tp),
        "solve_cpu_ratio_of_medians": statistics.median(c_j) / statistics.median(c_tp),
        "grid_sizes": len({r.get("grid_points") for r in ok}),
    }
    print(f"topp_jerk over {seeds} seeds: {len(ok)} OK, {summary['limit_violations']} with a "
          f"limit exceeded on the dense check; max distance from toppra's path "
          f"{summary['max_distance_from_toppra_path_rad']:.2e} rad; duration / toppra "
          f"min {summary['min_duration_over_toppra']:.4f}, median "
          f"{summary['median_duration_over_toppra']:.4f}; duration / 4x-finer reference max "
          f"{max(refs, default=float('nan')):.4f} ({len(refs)} seeds); solve median "
          f"{1e3 * summary['topp_jerk_solve_median_s']:.0f} ms (max "
          f"{1e3 * summary['topp_jerk_solve_max_s']:.0f} ms) vs toppra "
          f"{1e3 * summary['toppra_solve_median_s']:.1f} ms, ratio "
          f"{summary['solve_time_ratio_of_medians']:.0f}x; CPU median "
          f"{1e3 * summary['topp_jerk_solve_cpu_median_s']:.0f} ms (max "
          f"{1e3 * summary['topp_jerk_solve_cpu_max_s']:.0f} ms) vs toppra "
          f"{1e3 * summary['toppra_solve_cpu_median_s']:.1f} ms, ratio "
          f"{summary['solve_cpu_ratio_of_medians']:.0f}x")
    return {"summary": summary, "per_seed": rows}


def main(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    baseline = BASELINE
    if "--baseline" in argv:
        baseline = argv[argv.index("--baseline") + 1] or None
    problem = make_problem()
    out = {
        "plan_time": plan_time(baseline),
        "problem": {"dof": 6, "waypoints": 8, "seed": 0,
                    "max_velocity": problem.limits.max_velocity.tolist(),
                    "max_acceleration": problem.limits.max_acceleration.tolist(),
                    "max_jerk": problem.limits.max_jerk.tolist()},
        "toppra": bench_toppra(problem),
        "ruckig": bench_ruckig(problem),
        "plan": bench_plan(problem),
        "topp_jerk": bench_topp_jerk(),
        "topp_jerk_vs_baseline": topp_jerk_vs_baseline(baseline),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2))
    for row in out["toppra"][:-1]:
        print(f"TOPPRA {row['grid_points']:5d} pts: direct {1e3 * row['toppra_direct_call_s']:.1f}"
              f" ms, method {1e3 * row['toppra_method_s']:.1f} ms, T = "
              f"{row['toppra_duration_s']:.4f} s; certificate {1e3 * row['certificate_s']:.0f} "
              f"ms, T* = {row['certificate_duration_s']:.4f} s, ratio "
              f"{row['toppra_to_certificate_ratio']:.6f}; T / T(4000 pts) "
              f"{row['duration_over_4000_point_duration']:.4f}")
    ref = out["toppra"][-1]
    print(f"TOPPRA  4000 pts: direct {1e3 * ref['toppra_direct_call_s']:.1f} ms, T = "
          f"{ref['toppra_direct_duration_s']:.4f} s (untightened reference)")
    rk = out["ruckig"]
    print(f"Ruckig segment median {1e6 * rk['segment_calculate_median_s']:.1f} us (max "
          f"{1e6 * rk['segment_calculate_max_s']:.0f} us, p99 "
          f"{1e6 * rk['segment_calculate_p99_s']:.0f} us); chain (stop) "
          f"{1e3 * rk['chain_stop_at_waypoints_s']:.1f} ms, T = {rk['chain_stop_duration_s']:.4f}"
          f" s; chain (TOPPRA pass-through states) "
          f"{1e3 * rk['chain_toppra_pass_through_s']:.1f} ms, T = "
          f"{rk['chain_toppra_pass_through_duration_s']:.4f} s")
    for row in out["plan"]:
        dur = "-" if row["duration_s"] is None else f"{row['duration_s']:.4f} s"
        print(f"  {row['method']:24s} {row['status']:15s} {dur:>12s} {row['continuity']:3s} "
              f"{1e3 * row['solve_time_s']:7.1f} ms  exceeded: "
              f"{','.join(row['limits_exceeded']) or '-'}")
    pt = out["plan_time"]
    for side in ("before", "after"):
        if side in pt:
            r = pt[side]
            ratio = pt[f"{side}_plan_8_over_direct_toppra"]
            print(f"Plan ({side}): 6x8 every method {1e3 * r['plan_8']:.1f} ms median, direct "
                  f"toppra {1e3 * r['direct_toppra_8']:.2f} ms (x{ratio:.1f}); "
                  f"6x512 {1e3 * r['plan_512']:.0f} ms")
    if "after_over_before_plan_8" in pt:
        print(f"after / before: 6x8 {pt['after_over_before_plan_8']:.3f}, 6x512 "
              f"{pt['after_over_before_plan_512']:.3f}")
    tj = out["topp_jerk_vs_baseline"]
    if "before" in tj:
        print(f"topp_jerk solve, fresh processes ({tj['seeds']} seeds x {tj['rounds']} rounds): "
              f"CPU median {1e3 * tj['after']['cpu']:.0f} ms (toppra "
              f"{1e3 * tj['after']['toppra_cpu']:.1f} ms, x{tj['after_cpu_over_toppra']:.1f}) "
              f"vs {tj['baseline_commit']} {1e3 * tj['before']['cpu']:.0f} ms (x"
              f"{tj['before_cpu_over_toppra']:.1f}); after / before CPU "
              f"{tj['after_over_before_cpu']:.3f}, wall {tj['after_over_before_wall']:.3f}")
    print(f"written to {RESULTS}")
    return out


if __name__ == "__main__":
    main()
