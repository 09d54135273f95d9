"""What every part of request validation shares: the :class:`Collector` of field
violations, number formatting, Durations, finite values and waypoint times."""

from __future__ import annotations

import numpy as np

from service import errors
from service.errors import Violation

#: at most this many violations are listed in one error
MAX_VIOLATIONS = 50


class Collector:
    """Gathers violations; raises them together."""

    def __init__(self) -> None:
        self.items: list[Violation] = []

    def add(self, reason: str, path: str, description: str) -> None:
        if len(self.items) < MAX_VIOLATIONS:
            self.items.append(Violation(path, description, reason))

    def raise_if_any(self) -> None:
        if self.items:
            raise errors.from_violations(self.items)

    def __bool__(self) -> bool:
        return bool(self.items)


def fmt(value: float) -> str:
    return repr(float(value))


def duration_s(d) -> float:
    """A google.protobuf.Duration in s."""
    return d.seconds + d.nanos * 1e-9


def check_duration(bad: Collector, d, path: str) -> bool:
    ok = abs(d.nanos) < 1_000_000_000 and not (
        (d.seconds > 0 and d.nanos < 0) or (d.seconds < 0 and d.nanos > 0))
    if not ok:
        bad.add(errors.INVALID_TIME, path,
                f"malformed Duration (seconds={d.seconds}, nanos={d.nanos})")
    return ok


def finite(bad: Collector, values, path: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        for k in np.flatnonzero(~np.isfinite(arr)):
            bad.add(errors.INVALID_NUMBER, f"{path}[{k}]",
                    f"must be a finite number, got {fmt(arr[k])}")
    return arr


def waypoint_times(bad: Collector, points, prefix: str) -> np.ndarray | None:
    has = [p.HasField("time_from_start") for p in points]
    if not any(has):
        return None
    if not all(has):
        i = has.index(False)
        bad.add(errors.INVALID_TIME, f"{prefix}[{i}].time_from_start",
                "either every point has a time_from_start or none has; this one has none")
        return None
    times = np.empty(len(points))
    for i, p in enumerate(points):
        path = f"{prefix}[{i}].time_from_start"
        if not check_duration(bad, p.time_from_start, path):
            return None
        times[i] = duration_s(p.time_from_start)
    if times[0] != 0.0:
        bad.add(errors.INVALID_TIME, f"{prefix}[0].time_from_start",
                f"the first waypoint must be at 0 s, got {fmt(times[0])} s")
    for i in np.flatnonzero(np.diff(times) <= 0.0):
        bad.add(errors.NON_INCREASING_TIMES, f"{prefix}[{i + 1}].time_from_start",
                f"times must be strictly increasing: {fmt(times[i + 1])} s after "
                f"{fmt(times[i])} s")
    return times
