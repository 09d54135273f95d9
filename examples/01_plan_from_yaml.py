"""Plan a YAML request with every method, compare them, and evaluate one locally.

    python examples/01_plan_from_yaml.py [examples/ur5_joint.yaml] [--address HOST:PORT]

The returned trajectories are exact parametric forms (polynomial pieces): the client evaluates
them at any time without asking the server again.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from isochron_client import IsochronClient, load_request

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("request", nargs="?", default=str(HERE / "ur5_joint.yaml"))
    parser.add_argument("--address", default=os.environ.get("ISOCHRON_ADDRESS",
                                                            "localhost:50051"))
    args = parser.parse_args(argv)

    request = load_request(args.request)
    with IsochronClient(args.address, timeout=120.0) as client:
        plan = client.plan(request)

    print(f"{'method':24s} {'status':15s} {'T (s)':>8s} {'vel %':>7s} {'acc %':>7s} "
          f"limits")
    for r in plan:
        if not r.ok:
            print(f"{r.method:24s} {r.status:15s} {r.reason}: {r.message}")
            continue
        print(f"{r.method:24s} {r.status:15s} {r.duration:8.3f} "
              f"{100 * r.peak_use('velocity'):7.1f} {100 * r.peak_use('acceleration'):7.1f} "
              f"{'ok' if r.limits_ok else 'breaks ' + '+'.join(r.broken_limits)}")

    fastest = min((r for r in plan if r.ok and r.limits_ok), key=lambda r: r.duration,
                  default=None)
    if fastest is None:
        print("no method kept every limit")
        return
    traj = fastest.trajectory
    t = np.linspace(0.0, traj.duration, 5)
    print(f"\nfastest within the limits: {fastest.method} ({traj.duration:.3f} s, "
          f"{traj.pieces} pieces); positions (rad) at t = {np.round(t, 3)} s:")
    print(np.array2string(traj.positions(t), precision=4, suppress_small=True))


if __name__ == "__main__":
    main()
