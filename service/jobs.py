"""The solver work of one call, as a worker process runs it (:mod:`service.workers`).

Each job takes a :class:`solvers.problem.Deadline` built from the time the call has left,
the server configuration (the pool's shared argument, sent to a worker once) and the
request, and gives back plain data: wire bytes of the answer (or of its parts) and the
per-method figures the front end counts in its metrics. Nothing here knows about gRPC
contexts; the workers of a spread Plan take its methods one by one from a claim pipe they
share (:func:`service.claims.claim`).

The front end has validated the request already. A Plan without a robot model comes as its
validated :class:`service.validate.PlanInput` (plain data); one with a robot model comes as
its wire bytes and is validated again here, since a robot model does not travel between
processes (it holds the kinematics library's objects).
"""

from __future__ import annotations

import grpc
from isochron.v1 import isochron_pb2 as pb

from service import convert, errors, validate
from service.claims import claim
from service.config import ServerConfig
from service.errors import ServiceError
from solvers import plan as solver_plan
from solvers.problem import Deadline

#: (method, status, reason, solve time in s) of each method run
MethodStat = tuple[str, str, str, float]


def _solve(inp: validate.PlanInput, deadline: Deadline, methods=None):
    problem, shared = convert.build_problem(inp, deadline)
    names = methods if methods is not None else convert.select_methods(inp, problem)
    results = [convert.representable(r)
               for r in solver_plan.plan(problem, names, inp.options)]
    return results, shared, [_stat(r) for r in results]


def _stat(r) -> MethodStat:
    return r.method, r.status, r.reason or "", r.solve_time


def _claimed(inp: validate.PlanInput, deadline: Deadline, slot: int, names: list[str],
             groups: list[list[int]]):
    """The groups of ``names`` (lists of indices) this worker takes, one group at a time,
    from the spread call's claim slot until none is left (the items are the indices of
    ``groups``), each group's methods in its order: [(index in names, result)], shared
    diagnostics."""
    problem, shared = convert.build_problem(inp, deadline)
    indices, outcomes = [], []
    while (g := claim(slot)) is not None:
        members = groups[g]
        indices += members
        outcomes += solver_plan.solved(problem, [names[i] for i in members], inp.options)
    # the checks of this worker's share together, in one pass
    results = solver_plan.checked(problem, outcomes)
    return [(i, convert.representable(r)) for i, r in zip(indices, results, strict=True)], shared


def plan_payload(inp: validate.PlanInput, request: pb.PlanRequest) -> validate.PlanInput | bytes:
    """What the front end hands to :func:`plan` for a validated request: the PlanInput when
    it holds no robot model, else the request's wire bytes."""
    return inp if inp.robot is None else request.SerializeToString()


def plan(deadline: Deadline, config: ServerConfig, request: validate.PlanInput | bytes,
         share: tuple[int, list[str], list[list[int]]] | None = None) -> tuple[list, bytes]:
    """The methods of a Plan (``request`` from :func:`plan_payload`), solved and encoded:
    ``([(index, MethodResult wire bytes, figures)], the PlanResponse's diagnostics
    fields)``. ``share`` None: every method of the request's selection, indexed in its
    order; ``(slot, names, groups)``: this worker's share of a spread call, the groups of
    ``names`` it claims (:func:`service.claims.claim`), indexed in ``names``. The
    front end puts the PlanResponse together (:class:`service.plans.Spread`)."""
    inp = (validate.validate_plan(pb.PlanRequest.FromString(request), config)
           if isinstance(request, bytes) else request)
    if share is None:
        results, shared, _ = _solve(inp, deadline)
        indexed = list(enumerate(results))
    else:
        indexed, shared = _claimed(inp, deadline, *share)
    encoded = [(i, convert.encode_result_bytes(r, inp.joint_names,
                                               include_trajectory=not inp.omit_trajectories,
                                               sample_period=inp.sample_period), _stat(r))
               for i, r in indexed]
    deadline.check()
    return encoded, convert.encode_plan_diagnostics(shared)


def sample_solve(deadline: Deadline, config: ServerConfig, request: bytes):
    """The one method of a Sample request (re-solving form), solved.

    Returns the MethodResult wire bytes without its trajectory, the trajectory's arrays
    ``(breaks, poly, harmonic)`` for the front end to sample, and the method figures.
    """
    req = pb.SampleRequest.FromString(request)
    s = validate.validate_sample(req, config)
    (result,), _shared, stats = _solve(s.plan, deadline, [s.method])
    if not result.ok:
        raise ServiceError(
            grpc.StatusCode.FAILED_PRECONDITION, result.reason or errors.METHOD_FAILED,
            f"method {s.method!r} produced no trajectory: {errors.clip(result.message, 300)}",
            metadata={"method": s.method}, retry_after=None)
    traj = result.trajectory
    encoded = convert.encode_result_bytes(result, list(s.plan.joint_names),
                                          include_trajectory=False)
    return encoded, (traj.breaks, traj.poly, traj.harmonic), stats
