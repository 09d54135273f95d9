"""A pool of solver worker processes behind the gRPC front end.

The front end (gRPC threads) never solves: it validates, then hands the call's wire bytes to
an idle worker process (:mod:`service.jobs` runs there) and waits for the answer. So health,
reflection, ListRobots, ListMethods and bad input are answered by the front end within
milliseconds however busy the solvers are, and one request cannot take the server with it:

- the worker builds the call's :class:`solvers.problem.Deadline` from the time left (the
  client's deadline or the server's own cap on one request, whichever comes first) and a
  shared cancel flag the front end sets when the client cancels; solvers poll it;
- a worker still busy :data:`KILL_GRACE_S` after that time, or after a cancel, is killed
  (SIGKILL) and replaced; so is one whose resident memory passes the cap;
- a worker that dies (a native crash) fails only its call, as :class:`WorkerCrashed`;
- workers are started with ``spawn`` (no fork of a threaded gRPC process), run at a lower
  scheduling priority than the front end (nice 10) with one BLAS thread each (unless the
  environment sets one), ignore SIGINT and SIGTERM (the front end drains, then closes
  them), and exit when the front end dies.

:class:`WorkerPool` is thread safe; :meth:`WorkerPool.run` blocks the calling thread.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import multiprocessing as mp
import os
import pickle
import select
import signal
import threading
import time
import traceback
import weakref
from collections.abc import Callable
from dataclasses import dataclass

from service import metrics

log = logging.getLogger("isochron.workers")

_CTX = mp.get_context("spawn")
#: numpy's BLAS / OpenMP thread counts of a worker: one, unless the environment says
#: otherwise. A worker is one core of solver work; on the small matrices the solvers use
#: (batched eigenvalues, short products) extra BLAS threads only spin against the other
#: workers (a 512-waypoint Plan took 1.7x the CPU time with two threads on two cores)
WORKER_THREADS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: after the deadline or a cancel, the time a worker gets to stop by itself before SIGKILL
KILL_GRACE_S = 0.25
#: how often a waiting front-end thread looks at its worker (cancel, memory, time)
POLL_S = 0.02
#: scheduling priority of the workers below the front end (a busy machine still answers health)
WORKER_NICE = 10
#: the longest a worker may take to import the solvers and report ready
START_TIMEOUT_S = 120.0
_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


# --------------------------------------------------------------------------- outcomes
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


def _send(conn, message) -> None:
    """``conn.send(message)`` with the plain pickler (Connection.send builds a
    ForkingPickler and a buffer on every call; jobs and answers hold only plain data, and
    ``conn.recv`` reads either)."""
    conn.send_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))


# --------------------------------------------------------------------------- worker side
def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(3)
        time.sleep(0.25)


def _worker_main(conn, cancel, parent: int,
                 shared: tuple) -> None:  # pragma: no cover - in the child
    """Loop of a worker process: receive a job, run it with ``shared`` (the arguments every
    job gets, sent once at the start), send back the outcome."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with contextlib.suppress(OSError):  # the front end (health, listing) wins the CPU
        os.nice(WORKER_NICE)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    from service import errors, jobs
    from solvers.problem import Cancelled as SolverCancelled
    from solvers.problem import Deadline

    conn.send(("ready", os.getpid()))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            os._exit(0)
        if msg is None:
            os._exit(0)
        job_id, name, args, remaining = msg
        expires = None if remaining is None else time.monotonic() + remaining
        deadline = Deadline(expires_at=expires,
                            is_cancelled=lambda job_id=job_id: cancel.value == job_id)
        try:
            out = ("ok", getattr(jobs, name)(deadline, *shared, *args))
        except errors.ServiceError as err:
            out = ("error", errors.to_tuple(err))
        except SolverCancelled:
            out = ("cancelled", None)
        except Exception as err:  # reported as INTERNAL by the front end, with the trace
            out = ("internal", f"{type(err).__name__}: {err}\n{traceback.format_exc()}")
        try:
            _send(conn, out)
        except (BrokenPipeError, OSError):
            os._exit(0)


# --------------------------------------------------------------------------- front end side
class _Worker:
    def __init__(self, index: int, shared: tuple) -> None:
        self.index = index
        self.conn, child = _CTX.Pipe(duplex=True)
        self.cancel = _CTX.RawValue("q", 0)
        self.proc = _CTX.Process(target=_worker_main,
                                 args=(child, self.cancel, os.getpid(), shared),
                                 name=f"isochron-worker-{index}", daemon=True)
        self.proc.start()
        child.close()
        self._poll = select.poll()  # one for the worker's life (Connection.poll builds one)
        self._poll.register(self.conn.fileno(), select.POLLIN | select.POLLPRI)
        # opened once here, read with pread during calls: no file is opened on a request's
        # behalf
        try:
            self._statm = os.open(f"/proc/{self.proc.pid}/statm", os.O_RDONLY)
        except OSError:
            self._statm = -1

    def readable(self, timeout: float) -> bool:
        """``conn.poll(timeout)``: an answer, or a hang-up (the read then fails), within it."""
        return bool(self._poll.poll(timeout * 1e3))

    def wait_ready(self, timeout: float) -> bool:
        try:
            if self.conn.poll(timeout):
                return self.conn.recv()[0] == "ready"
        except (EOFError, OSError):
            pass
        return False

    def rss(self) -> int:
        try:
            return int(os.pread(self._statm, 128, 0).split()[1]) * _PAGE
        except (OSError, ValueError, IndexError):
            return 0

    def _close_statm(self) -> None:
        if self._statm >= 0:
            with contextlib.suppress(OSError):
                os.close(self._statm)
            self._statm = -1

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self.proc.kill()
        self.proc.join(5)
        self._close_statm()
        with contextlib.suppress(Exception):
            self.conn.close()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.conn.send(None)
        self.proc.join(1)
        if self.proc.is_alive():
            self.kill()
        self._close_statm()
        with contextlib.suppress(Exception):
            self.conn.close()


@dataclass
class Budget:
    """When the call's work must stop: ``until`` (monotonic s, None = never) and a callable
    telling whether the client is still there."""

    until: float | None
    is_active: Callable[[], bool] = lambda: True


#: the pools of this process, read by the busy and queued gauges when they are scraped
#: (nothing is counted on a call's path)
_POOLS: weakref.WeakSet = weakref.WeakSet()
metrics.WORKERS_BUSY.set_function(lambda: sum(len(p._busy) for p in list(_POOLS)))
metrics.WORKERS_QUEUED.set_function(lambda: sum(p._waiting for p in list(_POOLS)))


class WorkerPool:
    """``size`` solver worker processes; :meth:`run` runs one job in an idle one.

    ``memory_cap``: resident bytes a worker may reach during a job (0 = no cap).
    ``shared``: the arguments every job gets after its deadline (the server configuration),
    sent to each worker once when it starts rather than with every job.
    Raises RuntimeError at construction if a worker does not start.
    """

    def __init__(self, size: int, memory_cap: int = 0, shared: tuple = ()) -> None:
        self.size = size
        self.memory_cap = memory_cap
        self._shared = shared
        self._cond = threading.Condition()
        self._idle: list[_Worker] = []
        self._busy: set[_Worker] = set()
        self._starting = 0
        self._closed = False
        self._jobs = itertools.count(1)
        self._waiting = 0
        for name in WORKER_THREADS_ENV:  # inherited by the spawned workers
            os.environ.setdefault(name, "1")
        started = [_Worker(i, shared) for i in range(size)]
        failed = [w for w in started if not w.wait_ready(START_TIMEOUT_S)]
        if failed:
            for w in started:
                w.kill()
            codes = [w.proc.exitcode for w in failed]
            raise RuntimeError(f"{len(failed)} of {size} solver workers failed to start "
                               f"(exit codes {codes})")
        self._idle = started
        _POOLS.add(self)

    # ---------------------------------------------------------------- bookkeeping
    @property
    def pids(self) -> list[int]:
        with self._cond:
            return [w.proc.pid for w in (*self._idle, *self._busy)]

    def busy_pids(self) -> list[int]:
        with self._cond:
            return [w.proc.pid for w in self._busy]

    def _replace(self, dead: _Worker, why: str) -> None:
        """Kill ``dead`` (if alive) and start its replacement in the background."""
        dead.kill()
        metrics.WORKER_RESTARTS.labels(why).inc()
        log.warning("solver worker %s replaced", dead.proc.pid,
                    extra={"fields": {"reason": why, "exitcode": dead.proc.exitcode}})
        with self._cond:
            if self._closed:
                return
            self._starting += 1
        threading.Thread(target=self._start_one, args=(dead.index,), daemon=True,
                         name="isochron-worker-start").start()

    def _start_one(self, index: int) -> None:
        delay = 0.5
        while True:
            worker = _Worker(index, self._shared)
            ok = worker.wait_ready(START_TIMEOUT_S)
            with self._cond:
                if ok and not self._closed:
                    self._starting -= 1
                    self._idle.append(worker)
                    self._cond.notify()
                    return
                closed = self._closed
            worker.kill()
            if closed:
                return
            log.error("a replacement solver worker failed to start; retrying in %.1f s", delay)
            time.sleep(delay)
            delay = min(delay * 2, 10.0)

    def _acquire(self, budget: Budget) -> _Worker:
        with self._cond:
            self._waiting += 1
            try:
                while not self._idle:
                    if self._closed:
                        raise Closed("the server is shutting down")
                    if budget.until is not None and time.monotonic() >= budget.until:
                        raise Expired("no solver worker became free in time")
                    if not budget.is_active():
                        raise Cancelled("the call was cancelled while queued")
                    self._cond.wait(POLL_S * 5)
                worker = self._idle.pop()
                self._busy.add(worker)
                return worker
            finally:
                self._waiting -= 1

    def _release(self, worker: _Worker) -> None:
        with self._cond:
            self._busy.discard(worker)
            if self._closed:
                worker.close()
            else:
                self._idle.append(worker)
                self._cond.notify()

    def _drop(self, worker: _Worker, why: str) -> None:
        with self._cond:
            self._busy.discard(worker)
        self._replace(worker, why)

    # ---------------------------------------------------------------- the call
    def run(self, name: str, args: tuple, budget: Budget):
        """Run ``service.jobs.<name>(deadline, *shared, *args)`` in a worker; its result.

        Raises a :class:`PoolError` subclass for every way it can fail (see the module).
        """
        worker = self._acquire(budget)
        job_id = next(self._jobs)
        remaining = None if budget.until is None else max(0.0, budget.until - time.monotonic())
        try:
            _send(worker.conn, (job_id, name, args, remaining))
        except (BrokenPipeError, OSError):
            self._drop(worker, "crashed")
            raise WorkerCrashed(worker.proc.exitcode) from None
        kill_at = None if budget.until is None else budget.until + KILL_GRACE_S
        cancelled = signalled = False
        polls = 0
        while True:
            try:
                if worker.readable(POLL_S):
                    kind, payload = worker.conn.recv()
                    break
            except (EOFError, OSError):
                worker.proc.join(1)
                code = worker.proc.exitcode
                self._drop(worker, "crashed")
                raise WorkerCrashed(code) from None
            now = time.monotonic()
            if not signalled and not budget.is_active():
                # an expired deadline makes the call inactive too: that is no cancel
                signalled = True
                cancelled = budget.until is None or now < budget.until - 0.01
                worker.cancel.value = job_id
                kill_at = min(kill_at or now + KILL_GRACE_S, now + KILL_GRACE_S)
            if kill_at is not None and now >= kill_at:
                self._drop(worker, "cancelled" if cancelled else "deadline")
                raise (Cancelled if cancelled else Expired)("the solver worker was stopped")
            polls += 1
            if self.memory_cap and polls % 5 == 0:
                rss = worker.rss()
                if rss > self.memory_cap:
                    self._drop(worker, "memory")
                    raise MemoryCapExceeded(rss, self.memory_cap)
        self._release(worker)
        if kind == "ok":
            return payload
        raise JobFailed(kind, payload)

    def close(self) -> None:
        """Stop every worker (idle ones now, busy ones as their call ends or is dropped)."""
        with self._cond:
            self._closed = True
            idle, self._idle = self._idle, []
            self._cond.notify_all()
        for w in idle:
            w.close()

    def kill_all(self) -> None:
        """SIGKILL every worker (the end of a shutdown grace)."""
        with self._cond:
            self._closed = True
            workers = [*self._idle, *self._busy]
            self._cond.notify_all()
        for w in workers:
            w.kill()
