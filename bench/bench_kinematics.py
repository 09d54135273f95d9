"""Benchmark of the batched kinematics (:mod:`solvers.kinematics.batched`).

Measures, in one run, for each built-in robot and m samples (default tool frame, random
configurations in the joint box):

- ``fk``: ``RobotModel.fk_many`` against the per-sample Pinocchio loop it replaced
  (``pin.forwardKinematics`` + ``pin.updateFramePlacement`` per sample, one Data);
- ``fk_jacobian``: ``RobotModel.fk_jacobians`` (pose and LOCAL_WORLD_ALIGNED Jacobian in one
  pass) against the per-sample loop ``pin.computeJointJacobians`` + ``updateFramePlacement`` +
  ``getFrameJacobian``;
- ``jacobian``: ``RobotModel.jacobians`` against a loop of ``pin.computeFrameJacobian``;
- ``dls``: ``solvers.kinematics.dls.refine_many`` (Cartesian knots solved together) against
  a loop of ``dls.refine`` (one pose at a time, as the knot solver does), UR5, seeds 0.05 rad
  from the solutions.

Both sides run interleaved in the same process; best and median of the repeats are written
(the machine is shared, the best run is the steadier figure). The headline is UR5, m = 1000.

Run: ``python -m bench.bench_kinematics`` (``--quick`` for a smoke run); writes
``bench/results/kinematics.json``.
"""

from __future__ import annotations

import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from solvers.kinematics import dls
from solvers.kinematics.builtin import builtin_robots

RESULTS = Path(__file__).parent / "results" / "kinematics.json"


def loop_fk(model, fid, qs):
    data = model.createData()
    pos = np.empty((len(qs), 3))
    rot = np.empty((len(qs), 3, 3))
    for i, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        pl = pin.updateFramePlacement(model, data, fid)
        pos[i] = pl.translation
        rot[i] = pl.rotation
    return pos, rot


def loop_fk_jacobian(model, fid, qs):
    data = model.createData()
    m, nv = len(qs), model.nv
    pos, rot, jac = np.empty((m, 3)), np.empty((m, 3, 3)), np.empty((m, 6, nv))
    for i, q in enumerate(qs):
        pin.computeJointJacobians(model, data, q)
        pl = pin.updateFramePlacement(model, data, fid)
        jac[i] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        pos[i] = pl.translation
        rot[i] = pl.rotation
    return pos, rot, jac


def loop_jacobian(model, fid, qs):
    data = model.createData()
    out = np.empty((len(qs), 6, model.nv))
    for i, q in enumerate(qs):
        out[i] = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    return out


def interleaved(fns: dict, repeats: int) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return times


def bench_robot(name: str, m: int, repeats: int) -> list[dict]:
    robot = builtin_robots()[name]
    model, fid = robot.pin_model, robot.frame_id(None)
    lo, hi = robot.seed_box()
    qs = np.random.default_rng(0).uniform(lo, hi, (m, robot.dof))
    # the two sides agree (the unit tests prove it to 1e-12; here a guard on the figures)
    err = np.max(np.abs(robot.fk_jacobians(qs)[2] - loop_fk_jacobian(model, fid, qs)[2]))
    assert err < 1e-10, err
    pairs = {
        "fk": (lambda: robot.fk_many(qs), lambda: loop_fk(model, fid, qs)),
        "fk_jacobian": (lambda: robot.fk_jacobians(qs), lambda: loop_fk_jacobian(model, fid, qs)),
        "jacobian": (lambda: robot.jacobians(qs), lambda: loop_jacobian(model, fid, qs)),
    }
    rows = []
    for what, (batched, loop) in pairs.items():
        t = interleaved({"batched": batched, "loop": loop}, repeats)
        best_b, best_l = min(t["batched"]), min(t["loop"])
        med_b, med_l = statistics.median(t["batched"]), statistics.median(t["loop"])
        rows.append({
            "robot": name, "samples": m, "what": what, "repeats": repeats,
            "batched_best_s": best_b, "loop_best_s": best_l,
            "batched_median_s": med_b, "loop_median_s": med_l,
            "speedup_best": best_l / best_b, "speedup_median": med_l / med_b,
        })
        print(f"{name:12s} m={m:6d} {what:12s} batched {best_b * 1e3:8.3f} ms  "
              f"pinocchio loop {best_l * 1e3:8.3f} ms  speed-up x{best_l / best_b:5.2f} "
              f"(median x{med_l / med_b:5.2f})", flush=True)
    return rows


def bench_dls(m: int, repeats: int) -> dict:
    robot = builtin_robots()["ur5"]
    rng = np.random.default_rng(1)
    q_true = robot.home + rng.uniform(-0.5, 0.5, (m, 6))
    p_t, r_t = robot.fk_many(q_true)
    seeds = q_true + rng.uniform(-0.05, 0.05, q_true.shape)

    def loop():
        return [dls.refine(robot, s, (p, r)) for s, p, r in zip(seeds, p_t, r_t, strict=True)]

    ok_many = dls.refine_many(robot, seeds, p_t, r_t)[3]
    assert ok_many.all() and all(s.converged for s in loop())
    t = interleaved({"batched": lambda: dls.refine_many(robot, seeds, p_t, r_t),
                     "loop": loop}, repeats)
    best_b, best_l = min(t["batched"]), min(t["loop"])
    med_b, med_l = statistics.median(t["batched"]), statistics.median(t["loop"])
    print(f"{'ur5':12s} m={m:6d} {'dls':12s} batched {best_b * 1e3:8.3f} ms  "
          f"one-pose loop  {best_l * 1e3:8.3f} ms  speed-up x{best_l / best_b:5.2f} "
          f"(median x{med_l / med_b:5.2f})", flush=True)
    return {"robot": "ur5", "samples": m, "what": "dls", "repeats": repeats,
            "batched_best_s": best_b, "loop_best_s": best_l, "batched_median_s": med_b,
            "loop_median_s": med_l, "speedup_best": best_l / best_b,
            "speedup_median": med_l / med_b}


def main(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    repeats = 3 if quick else 30
    cases = [("ur5", 1000)] if quick else [
        ("ur5", 1000), ("ur5", 100), ("ur5", 10000), ("scara", 1000), ("planar_2dof", 1000)]
    rows = []
    for name, m in cases:
        rows += bench_robot(name, m, repeats if m <= 1000 else max(3, repeats // 5))
    for m in ((50,) if quick else (50, 200)):
        rows.append(bench_dls(m, max(3, repeats // 3)))
    out = {
        "python": platform.python_version(), "machine": platform.machine(),
        "pinocchio": pin.__version__,
        "note": "batched = RobotModel.fk_many / fk_jacobians / jacobians; loop = one Pinocchio "
                "call per sample (the implementation they replaced); dls: refine_many vs a "
                "loop of dls.refine; interleaved in one run, best and median wall time; "
                "shared 2-core machine",
        "results": rows,
    }
    if not quick:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(out, indent=2))
        print(f"wrote {RESULTS}")
    return out


if __name__ == "__main__":
    main()
