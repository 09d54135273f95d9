"""Cartesian sampling density (lecture §5, textbook §5): knot counts, path and timing deviation,
and the time of a Cartesian Plan, against a baseline commit in the same run.

``knots``: for lines and an arc on the built-in robots (the lecture's planar line and one near
full extension, a SCARA line, a 0.55 m UR5 line, a UR5 arc), for position tolerances 1 mm,
0.1 mm and 0.01 mm (orientation tolerance 10 rad/m times the position one), uniform and
adaptive knot placement, every method: the knot count, the path deviation (distance to the
nearest path point, what the tolerance bounds), the timing deviation (same-parameter error)
and the speed deviation, whether the tolerance is met, and the method's time.

``plan_time``: the whole server-side Cartesian Plan (validate, build the problem, every method)
of ``examples/planar_2dof_line.yaml`` and ``examples/scara_arc.yaml`` at 1 mm and of the UR5
line at 0.1 mm and 0.01 mm, each in a fresh subprocess (the second Plan of the process, as a
running server sees it; the first, cold, is recorded too), for this tree and for a baseline commit
(``git archive`` of it into a temporary directory, run the same way), alternating, :data:`REPEATS`
times each, so the ratios come from one run on one machine (the run of median CPU time per side;
every run's times beside it); wall and CPU time, knot counts per method for both.

``goals``: the issue's figures next to their goals (per Plan: 150 ms for the two examples at
1 mm, 300 ms / 1 s for the UR5 line at 0.1 / 0.01 mm; the spline's adaptive / uniform knots at
most 0.85 at 0.1 and 0.01 mm on the UR5 line; the best method at most 10 knots at 0.1 mm).

Run: ``python -m bench.bench_cartesian [--baseline COMMIT] [--quick]`` ->
``bench/results/cartesian.json`` (baseline default :data:`BASELINE`; ``--quick``: 1 mm and
0.1 mm only).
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
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def _q(rot):
    return Rotation.from_matrix(rot).as_quat()


#: the issue's 0.55 m UR5 line: start joints, displacement of the tool (same orientation; the
#: built-in UR5's base axes point the other way in x and y than the description it was measured
#: on, so the displacement is turned by a half turn about z)
UR5_START = np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0])
UR5_MOVE = np.array([0.45, 0.3, 0.1])


def ur5_line():
    robot = get_robot("ur5")
    p0, r0 = robot.fk(UR5_START)
    return robot, [CartesianPoint(p0, _q(r0)), CartesianPoint(p0 + UR5_MOVE, _q(r0))]


def cases():
    """(name, robot, points, seed) of the benchmark paths."""
    out = []
    planar = get_robot("planar_2dof")
    out.append(("planar_2dof lecture line", planar, [
        CartesianPoint(np.array([1.2, 0.4, 0.0]), IDENTITY),
        CartesianPoint(np.array([0.4, 1.2, 0.0]), IDENTITY)], None))
    out.append(("planar_2dof line near full extension", planar, [
        CartesianPoint(np.array([1.78, -0.2, 0.0]), IDENTITY),
        CartesianPoint(np.array([1.78, 0.2, 0.0]), IDENTITY)], None))
    scara = get_robot("scara")
    p0, r0 = scara.fk(scara.home)
    out.append(("scara line with yaw", scara, [
        CartesianPoint(p0, _q(r0)),
        CartesianPoint(np.array([0.25, 0.45, 0.2]),
                       _q(Rotation.from_rotvec([0, 0, 0.8]).as_matrix() @ r0))], scara.home))
    robot, points = ur5_line()
    out.append(("ur5 0.55 m line", robot, points, UR5_START))
    ur5 = get_robot("ur5")
    p0, r0 = ur5.fk(ur5.home)
    c = p0 + np.array([0.0, 0.1, -0.05])
    e1, e2 = np.array([0.0, -1.0, 0.0]), np.array([np.sqrt(0.5), 0.0, np.sqrt(0.5)])
    out.append(("ur5 arc through three points", ur5, [
        CartesianPoint(c + 0.1 * e1, _q(r0)),
        CartesianPoint(c + 0.1 * (np.cos(2.4) * e1 + np.sin(2.4) * e2),
                       _q(Rotation.from_rotvec([0, 0, 0.3]).as_matrix() @ r0),
                       shape="arc_through",
                       arc_via=c + 0.1 * (np.cos(1.2) * e1 + np.sin(1.2) * e2))], ur5.home))
    return out


def run(tolerances=TOLERANCES) -> dict:
    rows = []
    for name, robot, points, seed in cases():
        for tol in tolerances:
            for placement in ("uniform", "adaptive"):
                req = CartesianRequest(tuple(points), knot_placement=placement,
                                       position_tolerance=tol, orientation_tolerance=10 * tol,
                                       seed=seed)
                start = time.perf_counter()
                cpu = time.process_time()
                problem, _ = prepare(robot, req, robot.default_limits(),
                                     MotionType.COORDINATED, Deadline.none())
                results = plan(problem)
                total = time.perf_counter() - start
                for r in results:
                    d = r.cartesian_deviation
                    rows.append({
                        "case": name, "robot": robot.name, "tolerance_m": tol,
                        "placement": placement, "method": r.method, "status": r.status,
                        "knot_count": None if d is None else d.knot_count,
                        "path_deviation_m": None if d is None else d.max_position_error,
                        "path_orientation_rad": None if d is None else d.max_orientation_error,
                        "timing_deviation_m": None if d is None else d.timing_position_error,
                        "speed_deviation": None if d is None else d.speed_deviation,
                        "within_tolerance": None if d is None else d.within_tolerance,
                        "method_time_s": r.solve_time,
                    })
                rows.append({"case": name, "robot": robot.name, "tolerance_m": tol,
                             "placement": placement, "method": "(whole plan)",
                             "plan_time_s": total, "plan_cpu_s": time.process_time() - cpu})
                print(f"{name:38s} tol {tol:7.0e} {placement:8s} "
                      + " ".join(f"{r.method}={r.cartesian_deviation.knot_count}"
                                 if r.cartesian_deviation else f"{r.method}={r.status}"
                                 for r in results) + f"  {total:.2f} s", flush=True)
    return {"rows": rows, "summary": summarise(rows)}


#: the commit the plan times are compared with (the "before" of plan_time): the end of the
#: previous round of this work
BASELINE = "e784c2c"
#: Plans per side and request, alternating; the run of median CPU time is reported
REPEATS = 5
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
times = []
for _ in range(2):  # the first Plan in a process (cold), then one as a running server sees
    start, cpu = time.perf_counter(), time.process_time()
    problem, _ = build_problem(inp, Deadline.none())
    results = plan(problem, select_methods(inp, problem), inp.options)
    times.append((time.perf_counter() - start, time.process_time() - cpu))
out = {"plan_time_s": times[1][0], "plan_cpu_s": times[1][1], "cold_plan_time_s": times[0][0],
       "cold_plan_cpu_s": times[0][1], "methods": {}}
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


def _median_run(runs: list[dict]) -> dict:
    """The run of median CPU time, with every run's CPU and wall time beside it."""
    ordered = sorted(runs, key=lambda r: r["plan_cpu_s"])
    out = dict(ordered[len(ordered) // 2])
    out["runs_cpu_s"] = [r["plan_cpu_s"] for r in runs]
    out["runs_wall_s"] = [r["plan_time_s"] for r in runs]
    return out


def _ur5_line_request(path: Path, tol: float) -> str:
    """Write the request of the UR5 line with every method at ``tol`` (adaptive) to ``path``."""
    import yaml

    robot, points = ur5_line()
    spec = {"robot": "ur5",
            "cartesian_waypoints": {
                "knot_placement": "adaptive", "seed_positions": UR5_START.tolist(),
                "points": [{"position": p.position.tolist(), "orientation": p.quaternion.tolist()}
                           for p in points]},
            "cartesian_tolerance": {"position": tol, "orientation": 10 * tol}}
    path.write_text(yaml.safe_dump(spec))
    return str(path)


def plan_time(baseline: str | None = BASELINE, tolerances=(1e-4, 1e-5)) -> dict:
    """Whole-Plan time of the two example files and of the UR5 line, this tree vs
    ``baseline`` (one run, alternating)."""
    out = {"baseline_commit": baseline, "examples": {}}
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryDirectory() as req_dir:
        base_root = None
        if baseline:
            archive = subprocess.run(["git", "-C", str(REPO), "archive", baseline],
                                     capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
            base_root = Path(tmp)
        requests = [(e, e) for e in EXAMPLES] + [
            (f"ur5 0.55 m line at {tol * 1e3:g} mm",
             _ur5_line_request(Path(req_dir) / f"ur5_line_{tol:g}.yaml", tol))
            for tol in tolerances]
        for name, example in requests:
            runs = {"before": [], "after": []}
            for _ in range(REPEATS):  # alternating, so both sides see the same machine
                if base_root is not None:
                    runs["before"].append(_time_example(base_root, example))
                runs["after"].append(_time_example(REPO, example))
            row = {side: _median_run(r) for side, r in runs.items() if r}
            if "before" in row:
                for key in ("plan_time_s", "plan_cpu_s"):
                    if key in row["before"]:
                        row[f"after_over_before_{key[:-2]}"] = (row["after"][key]
                                                               / row["before"][key])
                row["knot_counts_before_after"] = {
                    m: [v["knot_count"], row["after"]["methods"].get(m, {}).get("knot_count")]
                    for m, v in row["before"]["methods"].items()}
            out["examples"][name] = row
            print(f"{name}: " + (f"before {row['before']['plan_time_s']:.2f} s, "
                                 if "before" in row else "")
                  + f"after {row['after']['plan_time_s']:.2f} s "
                    f"(cpu {row['after']['plan_cpu_s']:.2f} s)", flush=True)
    return out


def goals(result: dict) -> dict:
    """The issue's figures next to their goals."""
    out = {}
    limits = {EXAMPLES[0]: 0.150, EXAMPLES[1]: 0.150, "ur5 0.55 m line at 0.1 mm": 0.300,
              "ur5 0.55 m line at 0.01 mm": 1.0}
    for name, row in result.get("plan_time", {}).get("examples", {}).items():
        if name in limits:
            after = row["after"]
            out[f"plan time {name}"] = {
                "goal_s": limits[name], "wall_s": after["plan_time_s"],
                "cpu_s": after["plan_cpu_s"], "met": after["plan_cpu_s"] <= limits[name],
                "after_over_before_cpu": row.get("after_over_before_plan_cpu"),
                "after_over_before_wall": row.get("after_over_before_plan_time")}
    for r in result.get("summary", []):
        if r["case"] == "ur5 0.55 m line" and r["method"] == "cubic_spline" \
                and r["tolerance_m"] in (1e-4, 1e-5):
            out[f"cubic_spline adaptive/uniform at {r['tolerance_m'] * 1e3:g} mm"] = {
                "goal": 0.85, "value": r["adaptive_over_uniform"],
                "met": r["adaptive_over_uniform"] <= 0.85}
    best = [r for r in result.get("rows", []) if r.get("case") == "ur5 0.55 m line"
            and r.get("tolerance_m") == 1e-4 and r.get("within_tolerance")]
    if best:
        b = min(best, key=lambda r: r["knot_count"])
        out["best method knots at 0.1 mm on the UR5 line"] = {
            "goal": 10, "value": b["knot_count"], "method": b["method"],
            "placement": b["placement"], "met": b["knot_count"] <= 10}
    worse = [r for r in result.get("summary", []) if r["adaptive_knots"] > r["uniform_knots"]
             and r["adaptive_within"] and r["uniform_within"]]
    out["adaptive never more knots than uniform"] = {
        "met": not worse, "exceptions": [(r["case"], r["tolerance_m"], r["method"])
                                         for r in worse]}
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
    tolerances = TOLERANCES[:2] if "--quick" in argv else TOLERANCES
    start = time.perf_counter()
    result = {"plan_time": plan_time(baseline)}
    result.update(run(tolerances))
    result["goals"] = goals(result)
    result["meta"] = {"python": platform.python_version(), "machine": platform.machine(),
                      "cpus": os.cpu_count(), "total_s": time.perf_counter() - start,
                      "note": "one run; wall clock and CPU time of the planning process on a "
                              "shared machine; goals are judged on CPU time"}
    path = Path(__file__).parent / "results" / "cartesian.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(result, indent=1))
    print(json.dumps(result["goals"], indent=1))
    print(f"wrote {path} in {result['meta']['total_s']:.1f} s")


if __name__ == "__main__":
    main()
