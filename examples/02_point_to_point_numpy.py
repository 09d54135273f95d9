"""Rest-to-rest point-to-point motion from numpy arrays, no robot model: compare the lecture's
profiles (trapezoid eq. 13, sinusoidal eq. 16...) with TOPPRA (time-optimal) and Ruckig
(jerk-limited), for the three motion types of lecture section 2.

    python examples/02_point_to_point_numpy.py [--address HOST:PORT]
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from isochron_client import IsochronClient

JOINTS = ["a", "b", "c"]
START = np.array([0.0, 0.0, 0.0])  # rad
GOAL = np.array([2.0, -0.5, 0.1])  # rad
LIMITS = {"max_velocity": [1.0, 1.0, 2.0],  # rad/s
          "max_acceleration": [2.0, 2.0, 4.0],  # rad/s^2
          "max_jerk": [20.0, 20.0, 40.0]}  # rad/s^3


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", default=os.environ.get("ISOCHRON_ADDRESS",
                                                            "localhost:50051"))
    args = parser.parse_args(argv)
    with IsochronClient(args.address, timeout=60.0) as client:
        for motion in ("axis_by_axis", "simultaneous", "coordinated"):
            plan = client.plan(joint_names=JOINTS, positions=np.stack([START, GOAL]),
                               limits=LIMITS, motion_type=motion)
            print(f"\n{motion}:")
            for r in plan:
                if r.ok:
                    end = r.trajectory.positions(r.duration)
                    verdict = "ok" if r.limits_ok else "break " + "+".join(r.broken_limits)
                    print(f"  {r.method:24s} T = {r.duration:6.3f} s  "
                          f"peak |v| = {np.round(r.peaks('velocity'), 3)} rad/s  "
                          f"limits {verdict}  "
                          f"end error {np.abs(end - GOAL).max():.1e} rad")
                else:
                    print(f"  {r.method:24s} {r.status}: {r.message}")


if __name__ == "__main__":
    main()
