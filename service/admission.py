"""Admission control of solver calls (Plan, Sample): a bounded number in flight.

A solver call holds one slot from the moment it is admitted until its answer is sent (the
solve in a worker process, the wait for a free worker, and a Sample's streaming). Past
``cap`` slots a call is refused at once with RESOURCE_EXHAUSTED, reason ``OVERLOADED``, an
``ErrorInfo`` and a ``google.rpc.RetryInfo`` whose delay is the expected time for a slot to
come free (recent solve time times the calls ahead per worker). Health, reflection,
ListRobots, ListMethods and validation never take a slot.
"""

from __future__ import annotations

import contextlib
import threading

import grpc

from service import errors
from service.errors import ServiceError

#: bounds of the retry hint, s
MIN_RETRY_S, MAX_RETRY_S = 0.05, 30.0


class Admission:
    """At most ``cap`` solver calls in flight (0: no cap); ``workers`` serve them."""

    def __init__(self, cap: int, workers: int) -> None:
        self.cap = cap
        self.workers = max(1, workers)
        self._lock = threading.Lock()
        self._in_flight = 0
        self._mean_solve = 0.1  # s, exponentially weighted

    @property
    def in_flight(self) -> int:
        return self._in_flight

    def retry_after(self) -> float:
        ahead = max(1, self._in_flight - self.workers + 1)
        return min(MAX_RETRY_S, max(MIN_RETRY_S, self._mean_solve * ahead / self.workers))

    def observe_solve(self, seconds: float) -> None:
        with self._lock:
            self._mean_solve += 0.2 * (seconds - self._mean_solve)

    @contextlib.contextmanager
    def slot(self):
        """Hold a slot for the body; RESOURCE_EXHAUSTED (OVERLOADED) when none is free."""
        with self._lock:
            if self.cap and self._in_flight >= self.cap:
                delay = self.retry_after()
                raise ServiceError(
                    grpc.StatusCode.RESOURCE_EXHAUSTED, errors.OVERLOADED,
                    f"the server is at its cap of {self.cap} solver calls in flight; retry "
                    f"in about {delay:.2f} s or on another replica",
                    metadata={"max_concurrent_rpcs": str(self.cap),
                              "retry_after_ms": str(round(delay * 1e3))},
                    retry_after=delay)
            self._in_flight += 1
        try:
            yield
        finally:
            with self._lock:
                self._in_flight -= 1
