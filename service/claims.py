"""How the workers of one spread call share its items: claim pipes.

Before a spread call's jobs go out, the front end writes the item numbers, one byte each,
into a claim pipe of the call's own (:meth:`ClaimPipes.fill`); each worker of the call
reads one byte at a time (:func:`claim`) and runs that item, until none is left. A pipe's
read is atomic between processes, and there is no lock that a worker killed mid-claim
(deadline, cancel, memory cap) could leave held. A slot serves one call from its dispatch
until every worker of the call has answered or been killed, and is drained when freed and
before it is filled, so no late reader takes another call's items.
"""

from __future__ import annotations

import contextlib
import os
import threading

#: in a worker: the read ends of the pool's claim pipes, set at its start (:func:`attach`)
_READERS: list = []
#: most items one call can share (an item number is one byte)
MAX_ITEMS = 255


def attach(readers: list) -> None:
    """In a worker process, at its start: the read ends it claims from."""
    _READERS[:] = readers
    for reader in readers:
        os.set_blocking(reader.fileno(), False)


def claim(slot: int) -> int | None:
    """In a worker: the next item of the call whose claim pipe is ``slot``, or None when
    none is left."""
    try:
        got = os.read(_READERS[slot].fileno(), 1)
    except BlockingIOError:
        return None
    return got[0] if got else None


class ClaimPipes:
    """The front end's side: ``slots`` claim pipes made with the multiprocessing context
    ``ctx`` (their read ends go to every worker at its start, :attr:`readers`)."""

    def __init__(self, ctx, slots: int) -> None:
        self._pipes = [ctx.Pipe(duplex=False) for _ in range(slots)]
        for reader, _writer in self._pipes:
            os.set_blocking(reader.fileno(), False)
        self._free = list(range(slots))
        self._lock = threading.Lock()

    @property
    def readers(self) -> list:
        return [reader for reader, _writer in self._pipes]

    def take(self) -> int | None:
        """A free slot, or None when every one serves a call still running or stopping."""
        with self._lock:
            return self._free.pop() if self._free else None

    def fill(self, slot: int, items: int) -> None:
        """Slot ``slot`` holds the item numbers 0 .. items - 1 (at most :data:`MAX_ITEMS`),
        nothing else. OSError once :meth:`close` ran."""
        self._drain(slot)
        os.write(self._pipes[slot][1].fileno(), bytes(range(items)))

    def free(self, slot: int) -> None:
        """Give ``slot`` back, once every worker of its call is done."""
        self._drain(slot)  # what a failed call's workers left
        with self._lock:
            self._free.append(slot)

    def close(self) -> None:
        for reader, writer in self._pipes:
            reader.close()
            writer.close()

    def _drain(self, slot: int) -> None:
        reader = self._pipes[slot][0]
        with contextlib.suppress(OSError):  # empty (BlockingIOError), or closed at the end
            while os.read(reader.fileno(), 4096):
                pass
