"""The chunks of a Sample stream: a trajectory sampled at a period, checked against the cap.

Runs in the front end (evaluation is vectorised; a worker only solves). The stream polls
the client's deadline before every chunk.
"""

from __future__ import annotations

import math
import time

import grpc
import numpy as np
from isochron.v1 import isochron_pb2 as pb

from service import errors, metrics, validate, wire
from service.calls import Call
from service.config import ServerConfig
from solvers.problem import Deadline
from solvers.trajectory import Trajectory


def deadline_of(context: grpc.ServicerContext) -> Deadline:
    """The client's deadline and cancellation, as a Deadline to poll."""
    remaining = context.time_remaining()
    expires = None
    if remaining is not None and math.isfinite(remaining) and remaining < 1e7:
        expires = time.monotonic() + remaining
    return Deadline(expires_at=expires, is_cancelled=lambda: not context.is_active())


def stream(traj: Trajectory, result: pb.MethodResult | None, names: list[str],
                    period: float, chunk_size: int, config: ServerConfig, context,
                    call: Call):
    """The SampleResponse chunks of ``traj`` at ``period`` (the first carries ``result``,
    when there is one)."""
    estimate = traj.duration / period
    count = validate.sample_count(traj.duration, period) if estimate < 1e15 else None
    if count is None or count > config.max_samples:
        raise errors.invalid(
            errors.TOO_MANY_SAMPLES, "sample_period",
            f"{traj.duration!r} s at a period of {period!r} s gives "
            f"{count or f'about {estimate:.3g}'} samples, over the cap of "
            f"{config.max_samples}: use a longer period")
    deadline = deadline_of(context)
    times = traj.sample_times(period)
    total = len(times)
    call.fields["samples"] = total
    t0 = float(traj.breaks[0])
    for index, begin in enumerate(range(0, total, chunk_size)):
        deadline.check()
        t = times[begin:begin + chunk_size]
        chunk = pb.SampleResponse(joint_names=names, chunk_index=index, total_points=total)
        if index == 0 and result is not None:
            chunk.result.CopyFrom(result)
        fill_points(chunk, t, t0, traj)
        metrics.SAMPLES.inc(len(t))
        yield chunk


def fill_points(chunk: pb.SampleResponse, t, t0: float, traj) -> None:
    """Append the samples at times ``t`` (s) to ``chunk``: positions, velocities, accels."""
    ns = np.rint((np.asarray(t, dtype=float) - t0) * 1e9).astype(np.int64)
    chunk.MergeFromString(wire.encode_sample_points(
        ns, traj.evaluate(t, 0), traj.evaluate(t, 1), traj.evaluate(t, 2)))


