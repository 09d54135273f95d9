"""Python client of the Isochron trajectory service: a typed client, a CLI, plots.

The client only calls the service (``isochron.v1.TrajectoryService``); it evaluates the
returned parametric trajectories locally with its own small evaluator
(:class:`~isochron_client.trajectory.Trajectory`).
"""

from isochron_client.client import (
    CartesianDeviation,
    Diagnostic,
    IsochronClient,
    JointCheck,
    LimitCheck,
    MethodInfo,
    MethodResult,
    PlanResult,
    Robot,
    SampleChunk,
    SampledTrajectory,
    tls_credentials,
)
from isochron_client.errors import FieldViolation, IsochronError, RequestError
from isochron_client.request import build_plan_request, load_request
from isochron_client.trajectory import Samples, Trajectory

__all__ = [
    "CartesianDeviation",
    "Diagnostic",
    "FieldViolation",
    "IsochronClient",
    "IsochronError",
    "JointCheck",
    "LimitCheck",
    "MethodInfo",
    "MethodResult",
    "PlanResult",
    "RequestError",
    "Robot",
    "SampleChunk",
    "SampledTrajectory",
    "Samples",
    "Trajectory",
    "build_plan_request",
    "load_request",
    "tls_credentials",
]
