"""Errors as ``google.rpc.Status``: a canonical code, one ``ErrorInfo``, ``BadRequest``.

Every error the service answers is a :class:`ServiceError` turned into a rich status by
:func:`to_grpc_status` (package ``grpcio-status``): the canonical gRPC code, one
``google.rpc.ErrorInfo`` with a fixed UPPER_SNAKE ``reason`` and the domain
:data:`DOMAIN` (its metadata carries the request id), and, for bad input, one
``google.rpc.BadRequest`` with a field violation per bad field, naming the field path
(``joint_waypoints.points[3].positions[2]``) and the bad value in its description.

Clients read it back with ``grpc_status.rpc_status.from_call(err)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import grpc
from google.protobuf import any_pb2, duration_pb2
from google.rpc import code_pb2, error_details_pb2, status_pb2
from grpc_status import rpc_status

from solvers.errors import Reason

#: ErrorInfo.domain of every error this service answers
DOMAIN = "isochron.dev"

# Fixed reasons (ErrorInfo.reason). Solver reasons (INFEASIBLE, UNREACHABLE_POSE, ...) pass
# through unchanged from solvers.problem.SolverError.
INVALID_NUMBER = "INVALID_NUMBER"  # NaN or infinity
JOINT_COUNT_MISMATCH = "JOINT_COUNT_MISMATCH"
UNKNOWN_JOINT = "UNKNOWN_JOINT"
DUPLICATE_JOINT = "DUPLICATE_JOINT"
MISSING_JOINT = "MISSING_JOINT"  # a robot joint absent from joint_names
MIMIC_JOINT = "MIMIC_JOINT"  # a mimic joint named where only joints that can be planned go
NON_INCREASING_TIMES = "NON_INCREASING_TIMES"
INVALID_TIME = "INVALID_TIME"  # first time not 0, negative, or some points without a time
INVALID_LIMIT = "INVALID_LIMIT"  # zero / negative limit
MISSING_LIMIT = Reason.MISSING_LIMIT.value  # a needed limit given nowhere
POSITION_OUT_OF_RANGE = "POSITION_OUT_OF_RANGE"
UNKNOWN_ROBOT = "UNKNOWN_ROBOT"
MISSING_ROBOT = "MISSING_ROBOT"
MALFORMED_URDF = "MALFORMED_URDF"
UNKNOWN_FRAME = "UNKNOWN_FRAME"
UNKNOWN_METHOD = "UNKNOWN_METHOD"
DUPLICATE_METHOD = "DUPLICATE_METHOD"
MISSING_METHOD = "MISSING_METHOD"
UNKNOWN_OPTION = "UNKNOWN_OPTION"
INVALID_OPTION = Reason.INVALID_OPTION.value
MISSING_MOTION = "MISSING_MOTION"
NO_WAYPOINTS = "NO_WAYPOINTS"
INVALID_QUATERNION = "INVALID_QUATERNION"
INVALID_VALUE = "INVALID_VALUE"
INVALID_SAMPLE_PERIOD = "INVALID_SAMPLE_PERIOD"
REQUEST_TOO_LARGE = "REQUEST_TOO_LARGE"  # over a cap: waypoints, joints, grid points, chunk
TOO_MANY_SAMPLES = "TOO_MANY_SAMPLES"
RESPONSE_TOO_LARGE = "RESPONSE_TOO_LARGE"
METHOD_FAILED = "METHOD_FAILED"  # Sample of a method that produced no trajectory
# a method's result (not the RPC): its trajectory has non-finite values or a duration that a
# google.protobuf.Duration cannot hold (e.g. absurdly small limits or huge positions)
TRAJECTORY_OUT_OF_RANGE = "TRAJECTORY_OUT_OF_RANGE"
DEADLINE_EXCEEDED = "DEADLINE_EXCEEDED"
CANCELLED = "CANCELLED"
UNDECODABLE_REQUEST = "UNDECODABLE_REQUEST"  # not a valid message of the RPC's request type
OVERLOADED = "OVERLOADED"  # admission control: every slot for solver calls is taken
TIME_CAP_EXCEEDED = "TIME_CAP_EXCEEDED"  # the server's own cap on one request's time
MEMORY_CAP_EXCEEDED = "MEMORY_CAP_EXCEEDED"  # the solver worker grew past its memory cap
WORKER_CRASHED = "WORKER_CRASHED"  # the solver worker died (native crash): retryable
SHUTTING_DOWN = "SHUTTING_DOWN"
UNIMPLEMENTED = "UNIMPLEMENTED"  # no such RPC
UNAVAILABLE_FEATURE = "UNAVAILABLE_FEATURE"
INTERNAL = "INTERNAL"


@dataclass(frozen=True)
class Violation:
    """One bad field: its path in the request and what is wrong with it (with the value)."""

    field: str
    description: str
    reason: str = INVALID_VALUE


@dataclass
class ServiceError(Exception):
    """An error answered to the client as a rich ``google.rpc.Status``."""

    code: grpc.StatusCode
    reason: str
    message: str
    violations: list[Violation] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    retry_after: float | None = None  # s; sent as google.rpc.RetryInfo

    def __post_init__(self) -> None:
        super().__init__(self.message)

    def __str__(self) -> str:
        return f"{self.code.name} {self.reason}: {self.message}"


#: bounds of what one error echoes back (the trailers of a C-core client stop at 8 KiB)
MAX_SHOWN = 64  # characters of one echoed client value
MAX_MESSAGE = 512  # characters of the status message
MAX_DESCRIPTION = 256  # characters of one field violation's description
MAX_FIELD = 256  # characters of one field path (paths are built from bounded parts)
MAX_VIOLATIONS = 10
MAX_METADATA_VALUE = 128
MAX_STATUS_BYTES = 2048  # serialized google.rpc.Status (base64 in grpc-status-details-bin)


def clip(text: str, limit: int) -> str:
    """``text`` cut to at most ``limit`` characters, saying how much was left out."""
    text = str(text)
    if len(text) <= limit:
        return text
    tail = f"...[{len(text) - limit + 24} more chars]"
    return text[:max(0, limit - len(tail))] + tail


def shown(value, limit: int = MAX_SHOWN) -> str:
    """``repr(value)`` for an error message, cut to ``limit`` characters."""
    return clip(repr(value), limit)


def to_tuple(err: ServiceError) -> tuple:
    """Plain data of ``err`` (to carry it across processes); :func:`from_tuple` inverts."""
    return (err.code.name, err.reason, err.message,
            [(v.field, v.description, v.reason) for v in err.violations], dict(err.metadata),
            err.retry_after)


def from_tuple(data: tuple) -> ServiceError:
    code, reason, message, violations, metadata, retry_after = data
    return ServiceError(grpc.StatusCode[code], reason, message,
                        [Violation(*v) for v in violations], metadata, retry_after)


def invalid(reason: str, field_path: str, description: str) -> ServiceError:
    """INVALID_ARGUMENT with one field violation; the message is the description."""
    return ServiceError(grpc.StatusCode.INVALID_ARGUMENT, reason, f"{field_path}: {description}",
                        [Violation(field_path, description, reason)])


def from_violations(violations: list[Violation]) -> ServiceError:
    """INVALID_ARGUMENT for several violations; the reason is the first one's."""
    first = violations[0]
    more = f" (and {len(violations) - 1} more)" if len(violations) > 1 else ""
    return ServiceError(grpc.StatusCode.INVALID_ARGUMENT, first.reason,
                        f"{first.field}: {first.description}{more}", list(violations))


def _pack(message) -> any_pb2.Any:
    packed = any_pb2.Any()
    packed.Pack(message)
    return packed


def to_status_proto(err: ServiceError, request_id: str = "") -> status_pb2.Status:
    """The ``google.rpc.Status`` of ``err``: ErrorInfo first, then BadRequest if any, then
    RetryInfo when the error says when to retry.

    Bounded whatever the error echoes: the message, every description and metadata value are
    clipped (:func:`clip`), at most :data:`MAX_VIOLATIONS` violations are listed, and the
    serialized status stays under :data:`MAX_STATUS_BYTES` (violations are dropped from the
    end until it does; the message counts them).
    """
    metadata = {clip(k, 64): clip(v, MAX_METADATA_VALUE) for k, v in err.metadata.items()}
    if request_id:
        metadata["request_id"] = request_id
    violations = [error_details_pb2.BadRequest.FieldViolation(
        field=clip(v.field, MAX_FIELD), description=clip(v.description, MAX_DESCRIPTION))
        for v in err.violations]
    if len(violations) > MAX_VIOLATIONS:
        metadata["violations"] = str(len(violations))
    keep = min(len(violations), MAX_VIOLATIONS)
    while True:
        info = error_details_pb2.ErrorInfo(reason=err.reason, domain=DOMAIN, metadata=metadata)
        details = [_pack(info)]
        if keep:
            details.append(_pack(error_details_pb2.BadRequest(
                field_violations=violations[:keep])))
        if err.retry_after is not None:
            delay = duration_pb2.Duration()
            delay.FromNanoseconds(round(err.retry_after * 1e9))
            details.append(_pack(error_details_pb2.RetryInfo(retry_delay=delay)))
        status = status_pb2.Status(code=_code_number(err.code),
                                   message=clip(err.message, MAX_MESSAGE), details=details)
        if keep == 0 or status.ByteSize() <= MAX_STATUS_BYTES:
            return status
        keep -= 1
        metadata["violations"] = str(len(violations))


def to_grpc_status(err: ServiceError, request_id: str = "") -> grpc.Status:
    """A ``grpc.Status`` for ``context.abort_with_status``."""
    return rpc_status.to_status(to_status_proto(err, request_id))


def _code_number(code: grpc.StatusCode) -> int:
    number = code.value[0]
    if code_pb2.Code.Name(number) is None:  # pragma: no cover - every grpc code is a rpc code
        raise ValueError(code)
    return number
