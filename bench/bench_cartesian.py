"""Cartesian sampling density (lecture §5): knot counts, measured deviation, time per plan.

For lines and an arc on the built-in robots, for position tolerances 1 mm, 0.1 mm and
0.01 mm (orientation tolerance 10 rad/m times the position one), for uniform and adaptive
knot placement and for three joint interpolants (linear, cubic spline, task-velocity cubic):
the knot count chosen, the measured maximum deviation (dense FK, same path parameter),
whether it meets the tolerance, and the wall-clock time of the whole Cartesian plan
(``prepare`` + the knot searches of every method, one run); and one default Plan with every
registered method on the SCARA example.

``plan_time_examples``: the whole server-side Cartesian Plan (validate, build the problem,
every method) of ``examples/planar_2dof_line.yaml`` and ``examples/scara_arc.yaml``, each in
a fresh subprocess, for this tree and for a baseline commit (``git archive`` of it into a
temporary directory, run the same way), alternating, so the ratios come from one run on one
machine; knot counts and deviations per method are recorded for both.

Run: ``python -m bench.bench_cartesian [--baseline COMMIT]`` -> ``bench/results/cartesian.json``
(baseline default :data:`BASELINE`, the last commit before the knot-search speed-up).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from solvers.cartesian.reference import prepare
from solvers.cartesian.request import CartesianPoint, CartesianRequest
from solvers.kinematics.model import get_robot
from solvers.plan import plan
from solvers.problem import Deadline, MotionType

TOLERANCES = (1e-3, 1e-4, 1e-5)
METHODS = ("linear", "cubic_spline", "cubic_task_velocities")
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _q(rot):
    return Rotation.from_matrix(rot).as_quat()


def cases():
    """(name, robot, points) of the benchmark paths."""
    out = []
    planar = get_robot("planar_2dof")
    out.append(("planar_2dof line near full extension", planar, [
        CartesianPoint(np.array([1.78, -0.2, 0.0]), IDENTITY),
        CartesianPoint(np.array([1.78, 0.2, 0.0]), IDENTITY)]))
    scara = get_robot("scara")
    p0, r0 = scara.fk(scara.home)
    out.append(("scara line with yaw", scara, [
        CartesianPoint(p0, _q(r0)),
        CartesianPoint(np.array([0.25, 0.45, 0.2]),
                       _q(Rotation.from_rotvec([0, 0, 0.8]).as_matrix() @ r0))]))
    ur5 = get_robot("ur5")
    p0, r0 = ur5.fk(ur5.home)
    out.append(("ur5 line with SLERP", ur5, [
        CartesianPoint(p0, _q(r0)),
        CartesianPoint(p0 + np.array([0.15, 0.2, -0.05]),
                       _q(Rotation.from_rotvec([0, 0, 0.4]).as_matrix() @ r0))]))
    c = p0 + np.array([0.0, 0.1, -0.05])
    e1, e2 = np.array([0.0, -1.0, 0.0]), np.array([np.sqrt(0.5), 0.0, np.sqrt(0.5)])
    out.append(("ur5 arc through three points", ur5, [
        CartesianPoint(c + 0.1 * e1, _q(r0)),
        CartesianPoint(c + 0.1 * (np.cos(2.4) * e1 + np.sin(2.4) * e2),
                       _q(Rotation.from_rotvec([0, 0, 0.3]).as_matrix() @ r0),
                       shape="arc_through",
                       arc_via=c + 0.1 * (np.cos(1.2) * e1 + np.sin(1.2) * e2))]))
    return out


def run() -> dict:
    rows = []
    for name, robot, points in cases():
        for tol in TOLERANCES:
            for placement in ("uniform", "adaptive"):
                req = CartesianRequest(tuple(points), knot_placement=placement,
                                       position_tolerance=tol, orientation_tolerance=10 * tol,
                                       seed=robot.home)
                start = time.perf_counter()
                problem, _ = prepare(robot, req, robot.default_limits(),
                                     MotionType.COORDINATED, Deadline.none())
                prepared = time.perf_counter() - start
                results = plan(problem, list(METHODS))
                total = time.perf_counter() - start
                for r in results:
                    d = r.cartesian_deviation
                    rows.append({
                        "case": name, "robot": robot.name, "tolerance_m": tol,
                        "placement": placement, "method": r.method, "status": r.status,
                        "knot_count": None if d is None else d.knot_count,
                        "max_position_error_m": None if d is None else d.max_position_error,
                        "max_orientation_error_rad":
                            None if d is None else d.max_orientation_error,
                        "within_tolerance": None if d is None else d.within_tolerance,
                        "method_time_s": r.solve_time,
                    })
                rows.append({"case": name, "robot": robot.name, "tolerance_m": tol,
                             "placement": placement, "method": "(whole plan)",
                             "prepare_time_s": prepared, "plan_time_s": total})
                print(f"{name:38s} tol {tol:7.0e} {placement:8s} "
                      + " ".join(f"{r.method}={r.cartesian_deviation.knot_count}"
                                 if r.cartesian_deviation else f"{r.method}={r.status}"
                                 for r in results) + f"  {total:.2f} s", flush=True)
    return {"rows": rows, "summary": summarise(rows), "all_methods": all_methods()}


def all_methods() -> dict:
    """examples/scara_arc.yaml (arc through a via point, then a descent): every registered
    method, 1 mm / 0.01 rad, adaptive - the time of one whole default Cartesian Plan."""
    robot = get_robot("scara")
    q0 = IDENTITY
    q1 = Rotation.from_rotvec([0.0, 0.0, 1.0]).as_quat()
    pts = (CartesianPoint(np.array([0.5, 0.0, 0.25]), q0),
           CartesianPoint(np.array([0.2, 0.0, 0.25]), q1, shape="arc_through",
                          arc_via=np.array([0.35, 0.15, 0.25])),
           CartesianPoint(np.array([0.2, 0.0, 0.2]), q1))
    start = time.perf_counter()
    problem, _ = prepare(robot, CartesianRequest(pts), robot.default_limits(),
                         MotionType.COORDINATED, Deadline.none())
    results = plan(problem)
    total = time.perf_counter() - start
    out = {"case": "scara arc + line (examples/scara_arc.yaml)", "plan_time_s": total,
           "methods": {}}
    for r in results:
        d = r.cartesian_deviation
        out["methods"][r.method] = {
            "status": r.status, "time_s": r.solve_time,
            "knot_count": None if d is None else d.knot_count,
            "max_position_error_m": None if d is None else d.max_position_error,
            "within_tolerance": None if d is None else d.within_tolerance}
    print(f"all methods, scara arc + line: {total:.2f} s "
          + " ".join(f"{k}={v['knot_count']}" for k, v in out["methods"].items()))
    return out


#: the commit before the knot-search speed-up (the "before" of plan_time_examples)
BASELINE = "f76f392"
EXAMPLES = ("examples/planar_2dof_line.yaml", "examples/scara_arc.yaml")
REPO = Path(__file__).resolve().parents[1]

_TIME_ONE = """
import json, sys, time
import isochron_client
from service.config import ServerConfig
from service.convert import build_problem, select_methods
from service.validate import validate_plan
from solvers.plan import plan
from solvers.problem import Deadline

inp = validate_plan(isochron_client.load_request(sys.argv[1]), ServerConfig())
start = time.perf_counter()
problem, _ = build_problem(inp, Deadline.none())
results = plan(problem, select_methods(inp, problem), inp.options)
total = time.perf_counter() - start
out = {"plan_time_s": total, "methods": {}}
for r in results:
    d = r.cartesian_deviation
    out["methods"][r.method] = {
        "status": r.status, "time_s": r.solve_time,
        "knot_count": None if d is None else d.knot_count,
        "max_position_error_m": None if d is None else d.max_position_error,
        "max_orientation_error_rad": None if d is None else d.max_orientation_error,
        "within_tolerance": None if d is None else d.within_tolerance}
print(json.dumps(out))
"""


def _time_example(root: Path, example: str) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), str(root / "clients" / "python"),
                                         env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", _TIME_ONE, str(REPO / example)], env=env,
                         cwd=str(root), capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _ur5_ruckig_line(path: Path) -> str:
    """Write the request of Ruckig alone on the UR5 line at 1 mm / 0.01 rad (adaptive) - the
    case whose knot search used to run into its budget - to ``path``; returns its name."""
    import yaml

    robot = get_robot("ur5")
    p0, r0 = robot.fk(robot.home)
    r1 = Rotation.from_rotvec([0, 0, 0.4]).as_matrix() @ r0
    spec = {"robot": "ur5", "methods": ["ruckig"],
            "cartesian_waypoints": {
                "knot_placement": "adaptive", "seed_positions": robot.home.tolist(),
                "points": [{"position": p0.tolist(), "orientation": _q(r0).tolist()},
                           {"position": (p0 + np.array([0.15, 0.2, -0.05])).tolist(),
                            "orientation": _q(r1).tolist(), "shape": "line"}]},
            "cartesian_tolerance": {"position": 1e-3, "orientation": 1e-2}}
    path.write_text(yaml.safe_dump(spec))
    return str(path)


def plan_time_examples(baseline: str | None = BASELINE) -> dict:
    """Whole-Plan time of the two example files (and of Ruckig alone on the UR5 line), this
    tree vs ``baseline`` (one run)."""
    out = {"baseline_commit": baseline, "examples": {}}
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as req_dir:
        base_root = None
        if baseline:
            archive = subprocess.run(["git", "-C", str(REPO), "archive", baseline],
                                     capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
            base_root = Path(tmp)
        for example in EXAMPLES + (_ur5_ruckig_line(Path(req_dir) / "ur5_ruckig_line.yaml"),):
            row = {}
            if base_root is not None:
                row["before"] = _time_example(base_root, example)
            row["after"] = _time_example(REPO, example)
            if "before" in row:
                row["after_over_before_time"] = (row["after"]["plan_time_s"]
                                                 / row["before"]["plan_time_s"])
                row["knot_counts_before_after"] = {
                    m: [v["knot_count"], row["after"]["methods"].get(m, {}).get("knot_count")]
                    for m, v in row["before"]["methods"].items()}
            out["examples"][Path(example).name if example.startswith(req_dir) else example] = row
            print(f"{example}: " + (f"before {row['before']['plan_time_s']:.2f} s, "
                                    if "before" in row else "")
                  + f"after {row['after']['plan_time_s']:.2f} s", flush=True)
    return out


def summarise(rows) -> list[dict]:
    """Per case, tolerance and method: adaptive / uniform knot ratio (one run)."""
    out = []
    key = {(r["case"], r["tolerance_m"], r["method"], r["placement"]): r for r in rows
           if "knot_count" in r}
    for (case, tol, method, placement), r in key.items():
        if placement != "uniform":
            continue
        a = key.get((case, tol, method, "adaptive"))
        if a is None or not r["knot_count"] or not a["knot_count"]:
            continue
        out.append({"case": case, "tolerance_m": tol, "method": method,
                    "uniform_knots": r["knot_count"], "adaptive_knots": a["knot_count"],
                    "adaptive_over_uniform": a["knot_count"] / r["knot_count"],
                    "uniform_within": r["within_tolerance"],
                    "adaptive_within": a["within_tolerance"]})
    return out


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    baseline = BASELINE
    if "--baseline" in argv:
        baseline = argv[argv.index("--baseline") + 1] or None
    start = time.perf_counter()
    result = {"plan_time_examples": plan_time_examples(baseline)}
    result.update(run())
    result["meta"] = {"python": platform.python_version(), "machine": platform.machine(),
                      "total_s": time.perf_counter() - start,
                      "note": "one run; times are wall clock on a shared machine"}
    path = Path(__file__).parent / "results" / "cartesian.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(result, indent=1))
    print(f"wrote {path} in {result['meta']['total_s']:.1f} s")


if __name__ == "__main__":
    main()
