"""A Plan in the front end: its methods spread over idle solver workers, and the
PlanResponse put together from what the workers answer.

A joint-space Plan of several methods runs them side by side when more than one worker is
idle and no other call waits for one (:meth:`service.workers.WorkerPool.run_spread`, at
most ``--plan-workers`` of them). Each worker takes the next method not yet taken from a
claim pipe they share (:func:`service.claims.claim`), solves and encodes it
(:func:`service.jobs.plan`), until none is left; the list is ordered by each method's
recent solve time, the costliest first, so that the workers end close together (longest
first onto whichever is free). A method that builds on another's work (Ruckig on TOPPRA's
timing, ``Method.builds_on``) is taken together with it, so that the work is done once.
The answer lists the results in the order of the request's selection, byte for byte what
one worker would have answered but for what times the computation (solve times and timing
diagnostics).

A Cartesian Plan stays in one worker: its methods' knot searches share their measures (one
batch per refinement round), and every worker would prepare the Cartesian reference again.
"""

from __future__ import annotations

import grpc

from service import convert, errors
from service.claims import MAX_ITEMS
from service.config import ServerConfig
from service.errors import ServiceError
from service.jobs import MethodStat
from service.validate import PlanInput
from solvers.methods import METHODS
from solvers.problem import Deadline

#: weight of the newest solve time in a method's running mean
_NEW = 0.2


class MethodCosts:
    """The recent solve time of each method (exponentially weighted), what a claim weighs.
    Shared by the front end's threads; a lost update only makes a share less balanced."""

    def __init__(self) -> None:
        self._mean: dict[str, float] = {}

    def observe(self, stats: list[MethodStat]) -> None:
        for method, _status, _reason, seconds in stats:
            mean = self._mean.get(method)
            self._mean[method] = seconds if mean is None else mean + _NEW * (seconds - mean)

    def order(self, groups: list[list[str]]) -> list[int]:
        """The indices of ``groups`` (lists of method names), the costliest first (a
        method not seen yet weighs the mean of those seen)."""
        known = [self._mean[n] for g in groups for n in g if n in self._mean]
        default = sum(known) / len(known) if known else 1.0
        cost = [sum(self._mean.get(n, default) for n in g) for g in groups]
        return sorted(range(len(groups)), key=lambda i: -cost[i])


def groups(names: list[str]) -> list[list[int]]:
    """The indices of ``names`` in the groups a spread Plan runs each in one worker (in the
    order of their first method in ``names``): a method with the one it builds on
    (``Method.builds_on``, which runs first there, its memo then warm), every other method
    alone."""
    at = {name: i for i, name in enumerate(names)}

    def base(i: int) -> int | None:
        method = METHODS.get(names[i])
        return None if method is None else at.get(method.builds_on)

    def root_and_depth(i: int) -> tuple[int, int]:
        depth, seen = 0, {i}
        while (b := base(i)) is not None and b not in seen:
            i, depth = b, depth + 1
            seen.add(i)
        return i, depth

    out: dict[int, list[tuple[int, int]]] = {}
    for i in range(len(names)):
        root, depth = root_and_depth(i)
        out.setdefault(root, []).append((depth, i))
    ordered = sorted(out.values(), key=lambda members: min(i for _depth, i in members))
    return [[i for _depth, i in sorted(members)] for members in ordered]


def most_workers(inp: PlanInput, config: ServerConfig, pool_size: int) -> int:
    """How many workers the Plan ``inp`` may use at once."""
    if inp.cartesian is not None or len(inp.methods) == 1:
        return 1
    return pool_size if config.plan_workers == 0 else min(config.plan_workers, pool_size)


class Spread:
    """One Plan's jobs for the workers it got, and its answer from their parts."""

    def __init__(self, inp: PlanInput, payload, costs: MethodCosts) -> None:
        self.inp, self.payload, self.costs = inp, payload, costs

    def jobs(self, workers: int, slot: int | None) -> tuple[list[tuple[str, tuple]], int]:
        """``("plan", args)`` for each of ``workers`` workers and the items they share: the
        whole Plan for one; for more, the selection and its groups, the costliest first,
        to claim from the claim pipe ``slot`` (:meth:`service.workers.WorkerPool.run_spread`)."""
        if workers <= 1 or slot is None:
            return [("plan", (self.payload, None))], 0
        problem, _ = convert.build_problem(self.inp, Deadline.none())
        names = convert.select_methods(self.inp, problem)
        parts = groups(names)
        if len(parts) > MAX_ITEMS:  # a claim is one byte
            return [("plan", (self.payload, None))], 0
        ordered = [parts[i] for i in self.costs.order([[names[i] for i in g] for g in parts])]
        share = (slot, names, ordered)
        return [("plan", (self.payload, share))] * min(workers, len(parts)), len(ordered)

    def answer(self, parts: list, request_id: str,
               cap: int) -> tuple[bytes, list[MethodStat]]:
        """The PlanResponse wire bytes from the workers' parts (:func:`service.jobs.plan`),
        results in the selection's order, and every method's figures in that order;
        RESOURCE_EXHAUSTED (RESPONSE_TOO_LARGE) over ``cap`` bytes."""
        done = sorted((item for part in parts for item in part[0]), key=lambda item: item[0])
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
