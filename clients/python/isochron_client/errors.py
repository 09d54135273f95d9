"""Typed errors of the Isochron client.

The service answers a failed call with a ``google.rpc.Status``: a canonical gRPC code, one
``ErrorInfo`` (a fixed UPPER_SNAKE reason and a domain) and, for bad input, a ``BadRequest``
listing each field violation with its path (``joint_waypoints.points[3].positions[2]``) and
the bad value. :class:`IsochronError` carries all of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import grpc


@dataclass(frozen=True)
class FieldViolation:
    """One bad field of a request: its path and what is wrong with it."""

    field: str
    description: str


@dataclass(eq=False)
class IsochronError(Exception):
    """A failed RPC, with the details of its ``google.rpc.Status``.

    Attributes
    ----------
    code : grpc.StatusCode
    message : str
        The status message.
    reason : str
        ``ErrorInfo.reason`` (UPPER_SNAKE), "" when the server sent none (e.g. a deadline).
    domain : str
        ``ErrorInfo.domain``.
    metadata : dict
        ``ErrorInfo.metadata``.
    field_violations : list of FieldViolation
        ``BadRequest.field_violations``.
    """

    code: grpc.StatusCode
    message: str
    reason: str = ""
    domain: str = ""
    metadata: dict[str, str] = field(default_factory=dict)
    field_violations: list[FieldViolation] = field(default_factory=list)

    def __post_init__(self) -> None:
        Exception.__init__(self, str(self))

    def __str__(self) -> str:
        head = f"{self.code.name}"
        if self.reason:
            head += f" ({self.reason})"
        text = f"{head}: {self.message}"
        for v in self.field_violations:
            text += f"\n  {v.field}: {v.description}"
        return text

    @property
    def request_id(self) -> str:
        """The server's request id of the failed call (also in its logs), "" if unknown."""
        return self.metadata.get("request_id", "")

    @property
    def fields(self) -> list[str]:
        """The paths of the violated fields."""
        return [v.field for v in self.field_violations]

    @classmethod
    def from_rpc_error(cls, error: grpc.RpcError) -> IsochronError:
        """Decode a ``grpc.RpcError`` (unary or streaming) into an :class:`IsochronError`."""
        from google.rpc import error_details_pb2
        from grpc_status import rpc_status

        code = error.code() if hasattr(error, "code") else grpc.StatusCode.UNKNOWN
        message = error.details() if hasattr(error, "details") else str(error)
        reason = domain = ""
        metadata: dict[str, str] = {}
        violations: list[FieldViolation] = []
        try:
            status = rpc_status.from_call(error)
        except (ValueError, AttributeError, TypeError):
            status = None  # trailers inconsistent with the code: keep code + message
        if status is not None:
            message = status.message or message
            for detail in status.details:
                if detail.Is(error_details_pb2.ErrorInfo.DESCRIPTOR):
                    info = error_details_pb2.ErrorInfo()
                    detail.Unpack(info)
                    reason, domain, metadata = info.reason, info.domain, dict(info.metadata)
                elif detail.Is(error_details_pb2.BadRequest.DESCRIPTOR):
                    bad = error_details_pb2.BadRequest()
                    detail.Unpack(bad)
                    violations.extend(
                        FieldViolation(v.field, v.description) for v in bad.field_violations
                    )
        return cls(code, message or "", reason, domain, metadata, violations)


class RequestError(ValueError):
    """A request spec (dict or YAML) that cannot be turned into a ``PlanRequest``.

    Raised locally, before anything is sent; ``path`` names the offending key.
    """

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}" if path else message)
        self.path = path
