"""Plots of a plan: position, velocity, acceleration and jerk per joint, every method overlaid.

The curves come from local evaluation of each method's parametric trajectory
(:class:`~isochron_client.trajectory.Trajectory`); the joint limits the service checked are
drawn as dashed lines. matplotlib is imported lazily, with the Agg backend (no display).
A method that breaks a limit says so in the legend, as peak / limit ("acc ×3.1"), or ∞ where
the quantity is unbounded (an impulse at a knot, e.g. the acceleration of linear
interpolation: its plotted curve shows only the values between the knots). On a Cartesian
request the legend also gives each method's path deviation and speed deviation.

Every limited panel is scaled to its limits (``SCALE`` times the largest one), so a method
whose accelerations run to 100 times the limit (a stop-at-every-knot method on a continuous
path) does not flatten the others: where a curve runs off the panel, triangles on the panel's
edge, in the method's colour, mark when.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from isochron_client.client import PlanResult

#: a limited panel spans this multiple of its largest limit
SCALE = 1.3
_QUANTITIES = (("position", "rad", None), ("velocity", "rad/s", "velocity"),
               ("acceleration", "rad/s²", "acceleration"), ("jerk", "rad/s³", "jerk"))


def _broken_note(result) -> str:
    """" (acc ×3.1, jerk ∞; path 0.99 mm, speed 31 %)": the broken limits as peak / limit,
    ∞ where unbounded, and the Cartesian path and speed deviation when there is one."""
    short = {"velocity": "vel", "acceleration": "acc", "jerk": "jerk"}
    notes = []
    for quantity in result.broken_limits:
        use = result.peak_use(quantity)
        notes.append(f"{short[quantity]} {'∞' if use == float('inf') else f'×{use:.2g}'}")
    text = ", ".join(notes)
    d = result.cartesian_deviation
    if d is not None:
        cart = (f"path {1e3 * d.max_position_error:.3g} mm, "
                f"speed {100 * d.max_speed_deviation:.3g} %")
        text = f"{text}; {cart}" if text else cart
    return f" ({text})" if text else ""


def _limits(results, dof: int) -> dict[tuple[int, int], float]:
    """(row, joint) -> the limit the service checked there (from the first result that
    reports them)."""
    for result in results:
        if not result.joint_checks:
            continue
        out = {}
        for row, (_quantity, _unit, check) in enumerate(_QUANTITIES):
            if check is None:
                continue
            for j, joint in enumerate(result.joint_checks[:dof]):
                limit = getattr(joint, check).limit
                if limit > 0:
                    out[row, j] = limit
        return out
    return {}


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
    limits = _limits(results, dof)
    off = set()  # panels where some curve runs off the scale
    for m, result in enumerate(results):
        traj = result.trajectory
        t = np.union1d(np.linspace(0.0, traj.duration, points), traj.breakpoints)
        label = result.method + _broken_note(result)
        colour = cmap(m % 10)
        for row in range(len(_QUANTITIES)):
            values = traj.evaluate(t, row)
            for j in range(min(dof, traj.dof)):
                ax = axes[row, j]
                ax.plot(t, values[:, j], color=colour, lw=1.2,
                        label=label if (row == 0 and j == 0) else None)
                if (row, j) not in limits:
                    continue
                edge = SCALE * limits[row, j]
                for sign, marker in ((1.0, "^"), (-1.0, "v")):
                    beyond = sign * values[:, j] > edge
                    if np.any(beyond):
                        off.add((row, j))
                        ax.plot(t[beyond], np.full(int(beyond.sum()), sign * edge * 0.97),
                                ls="none", marker=marker, ms=4, color=colour, clip_on=False)
    # the limits the service checked, dashed; every limited panel scaled to them
    for (row, j), limit in limits.items():
        ax = axes[row, j]
        for sign in (1.0, -1.0):
            ax.axhline(sign * limit, color="0.4", ls="--", lw=0.8)
        ax.set_ylim(-SCALE * limit, SCALE * limit)
        if (row, j) in off:
            ax.text(0.01, 0.97, "▲▼ off the scale", transform=ax.transAxes, va="top",
                    fontsize="x-small", color="0.3")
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
