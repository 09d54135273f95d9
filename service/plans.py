"""A Plan in the front end: its methods spread over idle solver workers, and the
PlanResponse put together from what the workers answer.

A joint-space Plan of several methods runs them side by side when more than one worker is
idle and no other call waits for one (:meth:`service.workers.WorkerPool.run_spread`, at
most ``--plan-workers`` of them). Each worker takes the next method not yet taken from a
counter they share (:func:`service.worker_loop.claim`), solves and encodes it
(:func:`service.jobs.plan`), until none is left; the list is ordered by each method's
recent solve time, the costliest first, so that the workers end close together (longest
first onto whichever is free). The answer lists the results in the order of the request's
selection, byte for byte what one worker would have answered but for what times the
computation (solve times and timing diagnostics).

A Cartesian Plan stays in one worker: its methods' knot searches share their measures (one
batch per refinement round), and every worker would prepare the Cartesian reference again.
"""

from __future__ import annotations

import grpc

from service import convert, errors
from service.config import ServerConfig
from service.errors import ServiceError
from service.jobs import MethodStat
from service.validate import PlanInput
from solvers.problem import Deadline

#: weight of the newest solve time in a method's running mean
_NEW = 0.2


class MethodCosts:
    """The recent solve time of each method (exponentially weighted), what a share weighs.
    Shared by the front end's threads; a lost update only makes a share less balanced."""

    def __init__(self) -> None:
        self._mean: dict[str, float] = {}

    def observe(self, stats: list[MethodStat]) -> None:
        for method, _status, _reason, seconds in stats:
            mean = self._mean.get(method)
            self._mean[method] = seconds if mean is None else mean + _NEW * (seconds - mean)

    def order(self, names: list[str]) -> list[int]:
        """The indices of ``names``, the costliest method first (one not seen yet weighs
        the mean of those seen)."""
        known = [self._mean[n] for n in names if n in self._mean]
        default = sum(known) / len(known) if known else 1.0
        return sorted(range(len(names)), key=lambda i: -self._mean.get(names[i], default))


def most_workers(inp: PlanInput, config: ServerConfig, pool_size: int) -> int:
    """How many workers the Plan ``inp`` may use at once."""
    if inp.cartesian is not None or len(inp.methods) == 1:
        return 1
    return pool_size if config.plan_workers == 0 else min(config.plan_workers, pool_size)


class Spread:
    """One Plan's jobs for the workers it got, and its answer from their parts."""

    def __init__(self, inp: PlanInput, payload, costs: MethodCosts) -> None:
        self.inp, self.payload, self.costs = inp, payload, costs
        self.position: list[int] | None = None  # of each claimed method in the selection

    def jobs(self, workers: int, slot: int) -> list[tuple[str, tuple]]:
        """``("plan", args)`` for each of ``workers`` workers: the whole Plan for one; for
        more, the selection, costliest first, to claim from the shared counter ``slot``."""
        if workers <= 1:
            return [("plan", (self.payload, None))]
        problem, _ = convert.build_problem(self.inp, Deadline.none())
        names = convert.select_methods(self.inp, problem)
        self.position = self.costs.order(names)
        share = (slot, [names[i] for i in self.position])
        return [("plan", (self.payload, share))] * min(workers, len(names))

    def answer(self, parts: list, request_id: str,
               cap: int) -> tuple[bytes, list[MethodStat]]:
        """The PlanResponse wire bytes from the workers' parts (:func:`service.jobs.plan`),
        results in the selection's order, and every method's figures in that order;
        RESOURCE_EXHAUSTED (RESPONSE_TOO_LARGE) over ``cap`` bytes."""
        done = [item for part in parts for item in part[0]]
        if self.position is not None:
            done = [(self.position[i], r, s) for i, r, s in done]
            done.sort(key=lambda item: item[0])
        response = convert.encode_plan_response(
            self.inp.joint_names, [r for _i, r, _s in done], request_id,
            parts[0][1])  # every worker built the same problem: the same diagnostics
        size = len(response)
        if size > cap:
            raise ServiceError(
                grpc.StatusCode.RESOURCE_EXHAUSTED, errors.RESPONSE_TOO_LARGE,
                f"the response would be {size} bytes, over the cap of {cap}: set "
                "omit_trajectories, ask for fewer methods or waypoints, or stream one method "
                "with Sample", metadata={"response_bytes": str(size)})
        stats = [s for _i, _r, s in done]
        self.costs.observe(stats)
        return response, stats
