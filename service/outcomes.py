"""How a call to the solver worker pool (:mod:`service.workers`) can fail: one exception
class per outcome, each mapped to its gRPC status by :mod:`service.server`."""

from __future__ import annotations


class PoolError(Exception):
    """A call the pool could not complete; the subclass says why."""


class Expired(PoolError):
    """The call's time ran out (waiting for a worker, or in it: the worker was stopped)."""


class Cancelled(PoolError):
    """The client cancelled the call."""


class MemoryCapExceeded(PoolError):
    """The worker grew past the memory cap and was killed."""

    def __init__(self, rss: int, cap: int) -> None:
        super().__init__(f"{rss} bytes resident, over the cap of {cap}")
        self.rss, self.cap = rss, cap


class WorkerCrashed(PoolError):
    """The worker process died during the call (e.g. a native crash)."""

    def __init__(self, exitcode) -> None:
        super().__init__(f"the solver worker died (exit code {exitcode})")
        self.exitcode = exitcode


class Closed(PoolError):
    """The pool is shutting down."""


class JobFailed(PoolError):
    """The job raised in the worker: ``kind`` 'error' (a ServiceError as a tuple),
    'cancelled' (it stopped at a Deadline poll) or 'internal' (any other exception)."""

    def __init__(self, kind: str, payload) -> None:
        super().__init__(kind)
        self.kind, self.payload = kind, payload
