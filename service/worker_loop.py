"""What a solver worker process runs (started by :mod:`service.workers`): receive a job,
run ``service.jobs.<name>``, send back its outcome, until told to stop or orphaned.

A worker ignores SIGINT and SIGTERM (the front end drains, then closes it), runs at a
lower scheduling priority than the front end (:data:`WORKER_NICE`), and exits when the
front end dies. The front end's side of the pipe is :class:`service.workers.WorkerPool`.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import threading
import time
import traceback

#: scheduling priority of the workers below the front end (a busy machine still answers health)
WORKER_NICE = 10


def send(conn, message) -> None:
    """``conn.send(message)`` with the plain pickler (Connection.send builds a
    ForkingPickler and a buffer on every call; jobs and answers hold only plain data, and
    ``conn.recv`` reads either)."""
    conn.send_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(3)
        time.sleep(0.25)


def worker_main(conn, cancel, parent: int, shared: tuple,
                claims) -> None:  # pragma: no cover - in the child
    """Loop of a worker process: receive a job, run it with ``shared`` (the arguments every
    job gets, sent once at the start), send back the outcome: ``("ok", value)``,
    ``("error", ServiceError as a tuple)``, ``("cancelled", None)`` (it stopped at a
    Deadline poll) or ``("internal", trace)``. ``claims``: the read ends of the pool's
    claim pipes (:mod:`service.claims`)."""
    from service import claims as claim_pipes

    claim_pipes.attach(claims)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with contextlib.suppress(OSError):  # the front end (health, listing) wins the CPU
        os.nice(WORKER_NICE)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    from service import errors, jobs
    from solvers.plan import preload
    from solvers.problem import Cancelled as SolverCancelled
    from solvers.problem import Deadline

    preload()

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
            send(conn, out)
        except (BrokenPipeError, OSError):
            os._exit(0)
