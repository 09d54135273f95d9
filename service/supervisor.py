"""``--processes N``: N front ends (each with its own solver workers) on one port.

The supervisor forks N servers sharing the port through SO_REUSEPORT before any gRPC object
exists (gRPC's own multiprocessing pattern), restarts one that dies and forwards SIGTERM.
Child ``i`` serves metrics on ``metrics_port + i``. A child that fails to start makes the
supervisor stop the others and exit 1; a child whose supervisor dies (even by SIGKILL) ends
too (``PR_SET_PDEATHSIG``, and a watch on its parent pid).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import select
import signal
import socket
import threading
import time

from service import logs
from service.config import ServerConfig

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` does (SIGTERM by the kernel, then a pid watch)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)  # drain like any stop
        time.sleep(30)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="isochron-parent-watch").start()


@contextlib.contextmanager
def _reserve_port(host: str, port: int):
    """Bind (not listen) a SO_REUSEPORT socket so every child binds the same port."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host.strip("[]"), port))
    try:
        yield sock.getsockname()[1]
    finally:
        sock.close()


def supervise(config: ServerConfig) -> int:
    """Run ``config.processes`` servers; returns 0 after a clean stop, 1 if one failed to
    start."""
    from service import server as server_mod

    logs.configure(config.log_level)
    logger = logging.getLogger("isochron.supervisor")
    stopping = threading.Event()
    children: dict[int, int] = {}  # pid -> index
    supervisor_pid = os.getpid()
    ready_r, ready_w = os.pipe()

    def spawn(index: int, port: int) -> None:
        pid = os.fork()
        if pid == 0:  # child
            status = 1
            try:
                os.close(ready_r)
                die_with_parent(supervisor_pid)
                child = config.with_(port=port, processes=1)
                mport = config.metrics_port + index if config.metrics_port else 0
                status = server_mod.serve(child, announce=False, metrics_port=mport,
                                          ready_fd=ready_w)
            finally:
                os._exit(status)
        children[pid] = index

    def forward(signum, _frame):
        stopping.set()
        for pid in list(children):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGTERM)

    signal.signal(signal.SIGTERM, forward)
    signal.signal(signal.SIGINT, forward)
    failed = False
    with _reserve_port(config.host, config.port) as port:
        for i in range(config.processes):
            spawn(i, port)
        # announce only once every child has bound the port
        ready = 0
        deadline = time.monotonic() + 180.0
        while ready < config.processes and time.monotonic() < deadline:
            readable, _, _ = select.select([ready_r], [], [], 0.5)
            if readable:
                ready += len(os.read(ready_r, config.processes - ready))
            pid, _status = os.waitpid(-1, os.WNOHANG)
            if pid:  # a server process died while starting: give up
                children.pop(pid, None)
                break
        if ready < config.processes:
            logger.error("only %s of %s server processes started", ready, config.processes)
            failed = True
            forward(signal.SIGTERM, None)
        else:
            logger.info("supervising", extra={"fields": {"port": port,
                                                         "pids": list(children)}})
            print(f"isochron listening on port {port} ({config.processes} processes)",
                  flush=True)
        while children:
            try:
                pid, status = os.wait()
            except ChildProcessError:
                break
            index = children.pop(pid, None)
            if index is None:
                continue
            code = os.waitstatus_to_exitcode(status)
            if not stopping.is_set():
                logger.error("server process %s exited with %s; restarting", pid, code)
                time.sleep(1.0)
                if not stopping.is_set():
                    spawn(index, port)
    return 1 if failed else 0
