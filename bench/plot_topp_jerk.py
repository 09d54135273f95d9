"""Plot toppra beside topp_jerk on the benchmark problem (seed 0 of ``bench_optimal``).

Path velocity along the path, and the acceleration and jerk of the joint whose jerk limit
binds most, each against its limit. Run: ``python -m bench.plot_topp_jerk``; writes
``docs/topp_jerk.png``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bench.bench_optimal import make_problem  # noqa: E402
from solvers.plan import plan  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "docs" / "topp_jerk.png"


def main() -> Path:
    problem = make_problem(0)
    results = {r.method: r for r in plan(problem, ["toppra", "topp_jerk"])}
    lim = problem.limits
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), constrained_layout=True)
    for name, style in (("toppra", "C0"), ("topp_jerk", "C1")):
        r = results[name]
        grid = np.asarray(next(d for d in r.diagnostics if d.name == "grid").values)
        sd = np.asarray(next(d for d in r.diagnostics if d.name == "path_velocity").values)
        axes[0].plot(grid, sd, style, label=f"{name}: {r.trajectory.duration:.2f} s")
    traj = results["topp_jerk"].trajectory
    t = np.linspace(0.0, traj.duration, 4000)
    jerk = traj.evaluate(t, 3)
    joint = int(np.argmax(np.max(np.abs(jerk), axis=0) / lim.max_jerk))
    for name, style in (("toppra", "C0"), ("topp_jerk", "C1")):
        tr = results[name].trajectory
        tt = np.linspace(0.0, tr.duration, 4000)
        axes[1].plot(tt, tr.evaluate(tt, 2)[:, joint], style, label=name)
    axes[2].plot(t, jerk[:, joint], "C1", label="topp_jerk (toppra's is unbounded)")
    for ax, cap in ((axes[1], lim.max_acceleration[joint]), (axes[2], lim.max_jerk[joint])):
        ax.axhline(cap, color="k", lw=0.6, ls="--")
        ax.axhline(-cap, color="k", lw=0.6, ls="--")
    axes[0].set(xlabel="path parameter s (rad)", ylabel="path velocity sd (rad/s)")
    axes[1].set(xlabel="t (s)", ylabel=f"joint {joint} acceleration (rad/s²)")
    axes[2].set(xlabel="t (s)", ylabel=f"joint {joint} jerk (rad/s³)")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("6 joints, 8 waypoints: the same path, toppra vs jerk-limited topp_jerk")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=90)
    print(f"written to {OUT}")
    return OUT


if __name__ == "__main__":
    main()
