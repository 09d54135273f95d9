"""The knot searches of a Plan's methods run side by side, their measures made together.

A search is a generator: it yields a measure request, a (:class:`~solvers.cartesian.deviation.Job`,
:class:`~solvers.cartesian.deviation.Settings`) pair, and is sent back (Measure, seconds the
measure took) (or yields None while it waits for another search, and is sent None).
:func:`measured_now` runs one search, measuring each request at once; :func:`run_together`
runs several in rounds and measures what they ask for in a round in one
:func:`~solvers.cartesian.deviation.measure_many` pass, so the fixed cost of an evaluation of
the error channels is paid once a round rather than once a request.
"""

from __future__ import annotations

import time
from collections.abc import Generator

from solvers.cartesian.checker import Checker
from solvers.cartesian.deviation import Job, Settings, measure_many
from solvers.problem import Cancelled


def measured_now(checker: Checker, steps: Generator):
    """Run ``steps``, a generator yielding (job, settings) measure requests and sent
    (Measure, seconds the measure took), measuring each request at once; its return value."""
    reply = None
    while True:
        try:
            request = steps.send(reply)
        except StopIteration as done:
            return done.value
        if request is None:  # it waits for another generator: there is none here
            raise RuntimeError("a measure generator waits with nothing else running")
        start = time.perf_counter()
        m = measure_many(checker, [request[0]], request[1])[0]
        reply = (m, time.perf_counter() - start)


def run_together(checker: Checker, steps: list[Generator]) -> list:
    """Run the generators of :func:`measured_now` side by side, in rounds: in each, the
    requests they asked for (grouped by settings) are measured together, each generator is
    sent its Measure and its share of the time (by samples) and runs on to its next request,
    until all have returned; their return values, in order. Requests for a reported figure
    (``Settings.bound``) wait until no other request is left, and are measured together. A
    generator may yield None: it waits for another one (it is sent None after the others of
    the round). A request whose
    batch raises is measured alone, and what its measure raises is thrown into its
    generator; Cancelled (the deadline) goes through."""
    results: list = [None] * len(steps)
    pending: dict[int, tuple[Job, Settings] | None] = {}

    def advance(i: int, send=None, throw: BaseException | None = None) -> None:
        try:
            pending[i] = steps[i].throw(throw) if throw is not None else steps[i].send(send)
        except StopIteration as done:
            results[i] = done.value

    for i in range(len(steps)):
        advance(i)
    while pending:
        asked, pending = pending, {}
        real = {i: r for i, r in asked.items() if r is not None}
        if not real:
            raise RuntimeError("every measure generator waits for another one")
        # the reported figures (bounded, the costliest) wait until only they are left, so
        # that they are measured in one batch
        now = {i: r for i, r in real.items() if not r[1].bound} or real
        pending.update({i: r for i, r in real.items() if i not in now})
        groups: dict[Settings, list[int]] = {}
        for i, (_, settings) in now.items():
            groups.setdefault(settings, []).append(i)
        for settings, members in groups.items():
            start = time.perf_counter()
            try:
                found = measure_many(checker, [asked[i][0] for i in members], settings)
            except Cancelled:
                raise
            except Exception:  # noqa: BLE001 - each measured alone below: its own error
                for i in members:
                    start = time.perf_counter()
                    try:
                        m = measure_many(checker, [asked[i][0]], settings)[0]
                    except Cancelled:
                        raise
                    except Exception as err:  # noqa: BLE001 - that method's failure
                        advance(i, throw=err)
                        continue
                    advance(i, (m, time.perf_counter() - start))
                continue
            took = time.perf_counter() - start
            total = max(sum(m.samples for m in found), 1)
            for i, m in zip(members, found, strict=True):
                advance(i, (m, took * m.samples / total))
        for i, request in asked.items():
            if request is None:
                advance(i)
    return results
