"""The lecture's worked example (Fig. 2-4): the 2-DOF planar arm draws a straight line j1 -> j4.

Plans it with every method and prints, per method, how many Cartesian knots it needed and
the two measures the service keeps apart (dense forward kinematics): the path deviation (how
far the tip strays from the line: what the 1 mm tolerance bounds) and the timing deviation
(how far it is from where the requested time law puts it, and how far its speed is off). Then
plans ``linear`` again with a timing bound of 1 mm as well (dispensing along the line): more
knots, because joint-linear interpolation keeps a constant speed between knots while the time
law accelerates. Draws position/velocity/acceleration/jerk per joint into a PNG.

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
    print(f"\n{'method':24s} {'T (s)':>7s} {'knots':>6s} {'path (mm)':>10s} "
          f"{'timing (mm)':>12s} {'speed':>7s}  limits")
    for r in plan:
        if not r.ok:
            print(f"{r.method:24s} {r.status}: {r.reason}")
            continue
        d = r.cartesian_deviation
        print(f"{r.method:24s} {r.duration:7.3f} {d.knot_count:6d} "
              f"{1e3 * d.max_position_error:10.3f} {1e3 * d.max_timing_position_error:12.3f} "
              f"{100 * d.max_speed_deviation:6.1f}%  "
              f"{'ok' if r.limits_ok else 'breaks ' + '+'.join(r.broken_limits)}")
    request = load_request(HERE / "planar_2dof_line.yaml")
    request.cartesian_tolerance.timing_position = 1e-3  # m
    del request.methods[:]
    request.methods.append("linear")
    with IsochronClient(args.address, timeout=300.0) as client:
        (timed,) = client.plan(request).results
    d = timed.cartesian_deviation
    print(f"\nlinear with a 1 mm timing bound too: {d.knot_count} knots, path "
          f"{1e3 * d.max_position_error:.3f} mm, timing {1e3 * d.max_timing_position_error:.3f}"
          f" mm, within: {d.within_tolerance}")
    if args.plot:
        print(f"\nplot: {plot_plan(plan, args.plot, title='lecture Fig. 2-4: line j1 -> j4')}")


if __name__ == "__main__":
    main()
