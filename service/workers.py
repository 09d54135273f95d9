"""A pool of solver worker processes behind the gRPC front end.

The front end (gRPC threads) never solves: it validates, then hands the call's job to an
idle worker process (:mod:`service.worker_loop`, running :mod:`service.jobs`) and waits for
the answer; :meth:`WorkerPool.run_spread` runs one call's jobs side by side in several
workers when they are idle and no other call waits. So health,
reflection, ListRobots, ListMethods and bad input are answered by the front end within
milliseconds however busy the solvers are, and one request cannot take the server with it:

- the worker builds the call's :class:`solvers.problem.Deadline` from the time left (the
  client's deadline or the server's own cap on one request, whichever comes first) and a
  shared cancel flag the front end sets when the client cancels; solvers poll it;
- a worker still busy :data:`KILL_GRACE_S` after that time, or after a cancel, is killed
  (SIGKILL) and replaced; so is one whose resident memory passes the cap;
- a worker that dies (a native crash) fails only its call, as
  :class:`~service.outcomes.WorkerCrashed` (every way a call can fail is a class of
  :mod:`service.outcomes`);
- workers are started with ``spawn`` (no fork of a threaded gRPC process) with one BLAS
  thread each (unless the environment sets one).

:class:`WorkerPool` is thread safe; :meth:`WorkerPool.run` blocks the calling thread.
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import logging
import multiprocessing as mp
import multiprocessing.util  # noqa: F401 - its exit handler registered before ours (below)
import os
import select
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from service import metrics
from service.claims import ClaimPipes
from service.outcomes import (
    Cancelled,
    Closed,
    Expired,
    JobFailed,
    MemoryCapExceeded,
    PoolError,
    WorkerCrashed,
)
from service.worker_loop import send as _send
from service.worker_loop import worker_main as _worker_main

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
#: the longest a worker may take to import the solvers and report ready
START_TIMEOUT_S = 120.0
_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


class _Worker:
    def __init__(self, index: int, shared: tuple, claims) -> None:
        self.index = index
        self.conn, child = _CTX.Pipe(duplex=True)
        self.cancel = _CTX.RawValue("q", 0)
        self.proc = _CTX.Process(target=_worker_main,
                                 args=(child, self.cancel, os.getpid(), shared, claims),
                                 name=f"isochron-worker-{index}", daemon=True)
        self.proc.start()
        child.close()
        # a poll for the worker's life (Connection.poll builds one a call): an answer, or a
        # hang-up (the read then fails)
        self._poll = select.poll()
        self._poll.register(self.conn.fileno(), select.POLLIN | select.POLLPRI)
        # opened once here, read with pread during calls: no file is opened on a request's
        # behalf
        try:
            self._statm = os.open(f"/proc/{self.proc.pid}/statm", os.O_RDONLY)
        except OSError:
            self._statm = -1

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


@atexit.register
def _kill_pools_at_exit() -> None:
    """Workers ignore SIGTERM (the front end drains them first), and multiprocessing's own
    exit handler terminates, then joins, every child: registered after it, this runs
    first, so that a process that exits without stopping its server does not wait for
    its workers forever."""
    for pool in list(_POOLS):
        pool.kill_all()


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
        # a spread call's items go through a claim pipe of its own (service.claims); twice
        # as many as workers, since a call holds its slot until its killed workers are gone
        self._claims = ClaimPipes(_CTX, 2 * max(1, size))
        started = [_Worker(i, shared, self._claims.readers) for i in range(size)]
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
            worker = _Worker(index, self._shared, self._claims.readers)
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

    def _take_idle(self, most: int) -> list[_Worker]:
        """Up to ``most`` idle workers more for a call that holds one already; none while
        another call waits for a worker (spreading a call never delays a queued one)."""
        with self._cond:
            if most <= 0 or self._waiting or not self._idle:
                return []
            taken = self._idle[-most:]
            del self._idle[-len(taken):]
            self._busy.update(taken)
            return taken

    # ---------------------------------------------------------------- the call
    def run(self, name: str, args: tuple, budget: Budget):
        """Run ``service.jobs.<name>(deadline, *shared, *args)`` in a worker; its result.

        Raises a :class:`PoolError` subclass for every way it can fail (see the module).
        """
        return self.run_spread(lambda _workers, _slot: ([(name, args)], 0), budget, 1)[0]

    def run_spread(self, jobs_for: Callable[[int, int | None],
                                            tuple[Sequence[tuple[str, tuple]], int]],
                   budget: Budget, most: int) -> list:
        """Run jobs side by side, each in a worker of its own; their results, in order.

        One worker is waited for as by :meth:`run`; up to ``most - 1`` more are taken only if
        they are idle now and no other call waits for one. ``jobs_for(k, slot)`` gives the
        jobs ``(name, args)`` for the ``k`` workers taken (at most ``k``: the others go
        back) and how many items (at most 255) they share: ``slot``, None for one worker, is
        the claim pipe from which the jobs take the item numbers
        (:func:`service.claims.claim`). All jobs share ``budget``. The first failure of
        any job raises its :class:`PoolError` once the others have stopped: they are asked
        to (the cancel flag), and killed :data:`KILL_GRACE_S` later if they have not.
        """
        held = [self._acquire(budget), *self._take_idle(most - 1)]
        slot = self._claims.take() if len(held) > 1 else None
        if slot is None:  # one worker, or every slot still held by calls that are stopping
            for worker in held[1:]:
                self._release(worker)
            del held[1:]
        try:
            jobs, items = jobs_for(len(held), slot)
            jobs = list(jobs)[:len(held)]
            if items:
                try:
                    self._claims.fill(slot, items)
                except OSError as err:  # the pipes closed: the pool was shut down meanwhile
                    raise Closed("the server is shutting down") from err
        except BaseException:
            for worker in held:
                self._release(worker)
            if slot is not None:
                self._claims.free(slot)
            raise
        for worker in held[len(jobs):]:
            self._release(worker)
        del held[len(jobs):]
        failure: PoolError | None = None
        pending: dict[_Worker, int] = {}
        remaining = None if budget.until is None else max(0.0, budget.until - time.monotonic())
        for worker, (name, args) in zip(held, jobs, strict=True):
            job_id = next(self._jobs)
            try:
                _send(worker.conn, (job_id, name, args, remaining))
            except (BrokenPipeError, OSError):
                self._drop(worker, "crashed")
                failure = failure or WorkerCrashed(worker.proc.exitcode)
                continue
            pending[worker] = job_id
        try:
            return self._wait(pending, {w: i for i, w in enumerate(held)}, budget, failure)
        finally:
            if slot is not None:
                self._claims.free(slot)

    def _wait(self, pending: dict[_Worker, int], index: dict[_Worker, int], budget: Budget,
              failure: PoolError | None) -> list:
        """Collect the answers of the ``pending`` jobs (worker: job id), watching the
        client, the time, the workers' memory; their results by ``index``."""
        results: list = [None] * len(index)
        own = len(pending) > 1  # a poll of the call's own, or the one worker's
        if not own:
            poller = next(iter(pending))._poll if pending else None
        else:  # one poll over every worker of the call
            poller = select.poll()
            for worker in pending:
                poller.register(worker.conn.fileno(), select.POLLIN | select.POLLPRI)
        by_fd = {w.conn.fileno(): w for w in pending}
        kill_at = None if budget.until is None else budget.until + KILL_GRACE_S
        cancelled = stopping = False
        polls = 0
        while pending:
            for fd, _event in poller.poll(POLL_S * 1e3):
                worker = by_fd[fd]
                if worker not in pending:
                    continue
                del pending[worker]
                if own:
                    poller.unregister(fd)
                try:
                    kind, payload = worker.conn.recv()
                except (EOFError, OSError):
                    worker.proc.join(1)
                    code = worker.proc.exitcode
                    self._drop(worker, "crashed")
                    failure = failure or WorkerCrashed(code)
                    continue
                self._release(worker)
                if kind == "ok":
                    results[index[worker]] = payload
                else:
                    failure = failure or JobFailed(kind, payload)
            if not pending:
                break
            now = time.monotonic()
            if not stopping and (failure is not None or not budget.is_active()):
                # a failed job stops the others; so does an inactive call (an expired
                # deadline makes it inactive too: that is no cancel)
                stopping = True
                cancelled = failure is not None or budget.until is None \
                    or now < budget.until - 0.01
                for worker, job_id in pending.items():
                    worker.cancel.value = job_id
                kill_at = min(kill_at or now + KILL_GRACE_S, now + KILL_GRACE_S)
            if kill_at is not None and now >= kill_at:
                for worker in pending:
                    self._drop(worker, "cancelled" if cancelled else "deadline")
                raise failure or (Cancelled if cancelled else Expired)(
                    "the solver worker was stopped")
            polls += 1
            if self.memory_cap and polls % 5 == 0:
                for worker in list(pending):
                    rss = worker.rss()
                    if rss > self.memory_cap:
                        del pending[worker]
                        self._drop(worker, "memory")
                        failure = failure or MemoryCapExceeded(rss, self.memory_cap)
        if failure is not None:
            raise failure
        return results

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
        self._claims.close()  # no call runs any more
