"""Plots of a plan: position, velocity, acceleration and jerk per joint, every method overlaid.

The curves come from local evaluation of each method's parametric trajectory
(:class:`~isochron_client.trajectory.Trajectory`); the joint limits the service checked are
drawn as dashed lines. matplotlib is imported lazily, with the Agg backend (no display).
A method that breaks a limit says so in the legend, as peak / limit ("acc ×3.1"), or ∞ where
the quantity is unbounded (an impulse at a knot, e.g. the acceleration of linear
interpolation: its plotted curve shows only the values between the knots). Where a curve
goes far beyond its limit, that axis is clipped at ``CLIP`` times the limit (and says so) so
the other methods stay readable.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from isochron_client.client import PlanResult

#: axes of a limited quantity are clipped at this multiple of the limit
CLIP = 4.0
_QUANTITIES = (("position", "rad", None), ("velocity", "rad/s", "velocity"),
               ("acceleration", "rad/s²", "acceleration"), ("jerk", "rad/s³", "jerk"))


def _broken_note(result) -> str:
    """" (acc ×3.1, jerk ∞)": the broken limits as peak / limit, ∞ where unbounded."""
    short = {"velocity": "vel", "acceleration": "acc", "jerk": "jerk"}
    notes = []
    for quantity in result.broken_limits:
        use = result.peak_use(quantity)
        notes.append(f"{short[quantity]} {'∞' if use == float('inf') else f'×{use:.2g}'}")
    return f" ({', '.join(notes)})" if notes else ""


def plot_plan(plan: PlanResult, path: str | Path, *, width_px: int = 1600, height_px: int = 1000,
              dpi: int = 100, points: int = 600, title: str = "") -> Path:
    """Draw every OK method of ``plan`` into a PNG of ``width_px`` x ``height_px`` pixels.

    Rows: position, velocity, acceleration, jerk; columns: joints. Returns the path written.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    results = [r for r in plan.results if r.ok and r.trajectory is not None]
    names = list(plan.joint_names) or (
        list(results[0].trajectory.joint_names) if results else [])
    dof = max(1, len(names))
    fig, axes = plt.subplots(4, dof, figsize=(width_px / dpi, height_px / dpi), dpi=dpi,
                             squeeze=False, sharex=True)
    cmap = plt.get_cmap("tab10")
    for m, result in enumerate(results):
        traj = result.trajectory
        t = np.union1d(np.linspace(0.0, traj.duration, points), traj.breakpoints)
        label = result.method + _broken_note(result)
        for row in range(len(_QUANTITIES)):
            values = traj.evaluate(t, row)
            for j in range(min(dof, traj.dof)):
                axes[row, j].plot(t, values[:, j], color=cmap(m % 10), lw=1.2,
                                  label=label if (row == 0 and j == 0) else None)
    # The limits the service checked, from the first result that reports them. A curve far
    # beyond its limit would flatten every other one: such axes are clipped, and say so.
    for result in results:
        if not result.joint_checks:
            continue
        for row, (_quantity, _unit, check) in enumerate(_QUANTITIES):
            if check is None:
                continue
            for j, joint in enumerate(result.joint_checks[:dof]):
                limit = getattr(joint, check).limit
                if limit <= 0:
                    continue
                ax = axes[row, j]
                for sign in (1.0, -1.0):
                    ax.axhline(sign * limit, color="0.4", ls="--", lw=0.8)
                low, high = ax.get_ylim()
                if max(abs(low), abs(high)) > CLIP * limit:
                    ax.set_ylim(max(low, -CLIP * limit), min(high, CLIP * limit))
                    ax.text(0.01, 0.97, f"clipped at ±{CLIP:g}× limit", transform=ax.transAxes,
                            va="top", fontsize="x-small", color="0.3")
        break
    for j in range(dof):
        axes[0, j].set_title(names[j] if j < len(names) else f"joint {j}")
        axes[3, j].set_xlabel("t (s)")
        for row, (quantity, unit, _check) in enumerate(_QUANTITIES):
            axes[row, j].grid(True, alpha=0.3)
            if j == 0:
                axes[row, j].set_ylabel(f"{quantity} ({unit})")
    if results:
        fig.legend(loc="upper right", fontsize="small", ncol=min(4, len(results)))
    else:
        omitted = any(r.ok and r.trajectory is None for r in plan.results)
        fig.text(0.5, 0.5, "the response carries no trajectories (omit_trajectories was set)"
                 if omitted else "no method produced a trajectory", ha="center")
    if title:
        fig.suptitle(title, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    path = Path(path)
    fig.savefig(path, dpi=dpi, format="png")
    plt.close(fig)
    return path
