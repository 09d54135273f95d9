"""Feed a controller at its period from a Sample stream, chunk by chunk (constant memory).

A KUKA RSI or ABB EGM loop takes a setpoint every 4 ms, UR servoj every 2 ms: the stream's
first point is at t = 0 and its last exactly at the end, so the controller ends on the goal.

    python examples/04_stream_to_controller.py [--method trapezoid] [--period 0.002]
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
    parser.add_argument("--request", default=str(HERE / "ur5_joint.yaml"))
    parser.add_argument("--method", default="cubic_spline")
    parser.add_argument("--period", type=float, default=0.002, help="controller period, s")
    parser.add_argument("--address", default=os.environ.get("ISOCHRON_ADDRESS",
                                                            "localhost:50051"))
    args = parser.parse_args(argv)
    request = load_request(args.request)
    goal = np.array(request.joint_waypoints.points[-1].positions)
    sent, last = 0, None
    with IsochronClient(args.address, timeout=120.0) as client:
        for chunk in client.sample_chunks(request, method=args.method, period=args.period,
                                          chunk_size=500):
            if chunk.result is not None:
                print(f"{chunk.result.method}: {chunk.total_points} setpoints over "
                      f"{chunk.result.duration:.3f} s, joints {', '.join(chunk.joint_names)}")
            for t, q in zip(chunk.times, chunk.positions, strict=True):
                # a real cell would send q to the robot here and wait for the next tick
                sent, last = sent + 1, (t, q)
    t_end, q_end = last
    print(f"sent {sent} setpoints; last at t = {t_end:.6f} s, "
          f"{np.abs(q_end - goal).max():.1e} rad from the goal")


if __name__ == "__main__":
    main()
