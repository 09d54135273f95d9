"""The lecture's worked example (Fig. 2-4): the 2-DOF planar arm draws a straight line j1 -> j4.

Plans it with every method, prints how far each realised tip path strays from the line (the
service measures it by dense forward kinematics) and how many Cartesian knots each needed, and
draws position/velocity/acceleration/jerk per joint into a PNG.

    python examples/03_lecture_line.py [--plot line.png] [--address HOST:PORT]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from isochron_client import IsochronClient, load_request
from isochron_client.plot import plot_plan

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", default="lecture_line.png", help="PNG to write ('' = none)")
    parser.add_argument("--address", default=os.environ.get("ISOCHRON_ADDRESS",
                                                            "localhost:50051"))
    args = parser.parse_args(argv)
    with IsochronClient(args.address, timeout=300.0) as client:
        plan = client.plan(load_request(HERE / "planar_2dof_line.yaml"))
    for name, diag in plan.diagnostics.items():
        print(f"{name}: {diag.values.tolist() if diag.values.size else ''} {diag.unit} "
              f"{diag.text}")
    print(f"\n{'method':24s} {'T (s)':>7s} {'knots':>6s} {'dev (mm)':>9s}  limits")
    for r in plan:
        if not r.ok:
            print(f"{r.method:24s} {r.status}: {r.reason}")
            continue
        d = r.cartesian_deviation
        knots = d.knot_count if d else 0
        dev = f"{1e3 * d.max_position_error:9.3f}" if d else f"{'-':>9s}"
        print(f"{r.method:24s} {r.duration:7.3f} {knots:6d} {dev}  "
              f"{'ok' if r.limits_ok else 'breaks ' + '+'.join(r.broken_limits)}")
    if args.plot:
        print(f"\nplot: {plot_plan(plan, args.plot, title='lecture Fig. 2-4: line j1 -> j4')}")


if __name__ == "__main__":
    main()
