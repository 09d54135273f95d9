"""Per-call plumbing of the front end: request id, headers, errors, metrics, log line.

Each RPC of TrajectoryService, through :func:`unary` / :func:`stream`:

- gets a request id (the client's ``x-request-id`` metadata if it sent a sane one, else a
  fresh one), returned as initial metadata ``x-request-id``, in ``PlanResponse.request_id``,
  in the ``ErrorInfo`` metadata of errors, and in every log line;
- sends its response headers only together with its answer (the first message, or the
  error status), never when the handler starts: a call whose replica dies before it
  answered has received nothing, so a client's retry policy can move it to another replica;
- answers errors as ``google.rpc.Status`` (:mod:`service.errors`); an undecodable request
  is INVALID_ARGUMENT (UNDECODABLE_REQUEST), an uncaught exception INTERNAL with the
  request id, never UNKNOWN;
- is counted with its final code and timed in Prometheus (:mod:`service.metrics`) and
  logged as one JSON line.

:func:`service_handler` registers the servicer's methods for every RPC of the service
descriptor, with a lenient request parser (:class:`Undecodable`) and a response serializer
that passes wire bytes (a worker's answer) through untouched; :class:`UnknownMethods`
answers (and counts) UNIMPLEMENTED for any other method.
"""

from __future__ import annotations

import functools
import logging
import re
import time

import grpc
from google.protobuf import message_factory

from service import errors, logs, metrics
from service.errors import ServiceError
from solvers.problem import Cancelled

log = logging.getLogger("isochron.rpc")

REQUEST_ID_HEADER = "x-request-id"
_SANE_ID = re.compile(r"^[A-Za-z0-9._:-]{1,64}$")


def request_id_of(context: grpc.ServicerContext) -> str:
    for key, value in context.invocation_metadata() or ():
        if key == REQUEST_ID_HEADER and isinstance(value, str) and _SANE_ID.match(value):
            return value
    return logs.new_request_id()


def stopped_error(context: grpc.ServicerContext) -> ServiceError:
    """DEADLINE_EXCEEDED or CANCELLED for a call that stopped at a deadline poll."""
    remaining = context.time_remaining()
    if remaining is not None and remaining <= 1e-3:
        return ServiceError(grpc.StatusCode.DEADLINE_EXCEEDED, errors.DEADLINE_EXCEEDED,
                            "the deadline passed before the answer was complete")
    return ServiceError(grpc.StatusCode.CANCELLED, errors.CANCELLED, "the call was cancelled")


class Undecodable:
    """What the lenient parser gives for bytes that are not a valid request message."""

    def __init__(self, err: Exception) -> None:
        self.error = err


class _Status(grpc.Status):
    def __init__(self, code, details, trailing_metadata) -> None:
        self.code, self.details, self.trailing_metadata = code, details, trailing_metadata


class Call:
    """Bookkeeping of one RPC: request id, timing, metrics, the log line, the error answer."""

    def __init__(self, rpc: str, context: grpc.ServicerContext) -> None:
        self.rpc = rpc
        self.context = context
        self.start = time.perf_counter()
        self.request_id = request_id_of(context)
        self.fields: dict = {}
        self.done = False
        self._headers_sent = False
        metrics.in_flight(rpc).inc()

    def send_headers(self) -> None:
        """Response headers (with ``x-request-id``), once, just before the answer."""
        if not self._headers_sent:
            self._headers_sent = True
            self.context.send_initial_metadata(((REQUEST_ID_HEADER, self.request_id),))

    def finish(self, code: str, message: str = "", level: int = logging.INFO,
               exc_info=None) -> None:
        if self.done:
            return
        self.done = True
        elapsed = time.perf_counter() - self.start
        metrics.in_flight(self.rpc).dec()
        metrics.observe_rpc(self.rpc, code, elapsed)
        if log.isEnabledFor(level):
            fields = {"request_id": self.request_id, "rpc": self.rpc, "code": code,
                      "duration_ms": round(elapsed * 1e3, 3), "peer": self.context.peer(),
                      **self.fields}
            log.log(level, message or f"{self.rpc} {code}", extra={"fields": fields},
                    exc_info=exc_info)

    def error(self, err: BaseException) -> ServiceError:
        """The ServiceError to answer for ``err`` (logged and counted here)."""
        if isinstance(err, ServiceError):
            self.fields["reason"] = err.reason
            self.finish(err.code.name, f"{self.rpc} {err.code.name}: "
                        f"{errors.clip(err.message, 300)}")
            return err
        if isinstance(err, Cancelled):  # a streaming call's own deadline poll
            return self.error(stopped_error(self.context))
        self.fields["reason"] = errors.INTERNAL
        self.finish("INTERNAL", f"{self.rpc} internal error: {type(err).__name__}: {err}",
                    logging.ERROR, exc_info=(type(err), err, err.__traceback__))
        return ServiceError(grpc.StatusCode.INTERNAL, errors.INTERNAL,
                            f"internal error (request id {self.request_id}); see the server "
                            "log")

    def abort(self, err: ServiceError) -> None:
        status = errors.to_grpc_status(err, self.request_id)
        self.send_headers()
        self.context.abort_with_status(_Status(status.code, status.details,
                                               status.trailing_metadata))

    def check_decoded(self, request) -> None:
        if isinstance(request, Undecodable):
            raise ServiceError(
                grpc.StatusCode.INVALID_ARGUMENT, errors.UNDECODABLE_REQUEST,
                f"the request is not a valid {self.rpc} request message "
                f"({errors.clip(request.error, 120)}); strings must be UTF-8")


def unary(rpc: str):
    """Decorator of a unary handler ``fn(self, request, context, call)``."""
    def wrap(fn):
        @functools.wraps(fn)
        def handler(self, request, context):
            call = Call(rpc, context)
            try:
                call.check_decoded(request)
                response = fn(self, request, context, call)
            except Exception as err:  # every failure becomes a rich status, never UNKNOWN
                call.abort(call.error(err))
            call.send_headers()
            call.finish("OK")
            return response

        return handler

    return wrap


def stream(rpc: str):
    """Decorator of a server-streaming handler (a generator) ``fn(self, request, ...)``."""
    def wrap(fn):
        @functools.wraps(fn)
        def handler(self, request, context):
            call = Call(rpc, context)
            try:
                call.check_decoded(request)
                for message in fn(self, request, context, call):
                    call.send_headers()
                    yield message
            except GeneratorExit:  # the client went away mid-stream
                call.finish("CANCELLED")
                raise
            except Exception as err:
                call.abort(call.error(err))
            call.send_headers()
            call.finish("OK")

        return handler

    return wrap


# --------------------------------------------------------------------------- registration
def _parser(cls):
    def parse(data: bytes):
        try:
            return cls.FromString(data)
        except Exception as err:  # DecodeError, invalid UTF-8 in a string field, ...
            return Undecodable(err)

    return parse


def _serialize(message) -> bytes:
    return message if isinstance(message, bytes) else message.SerializeToString()


def service_handler(service_descriptor, servicer) -> grpc.GenericRpcHandler:
    """A handler of every RPC of ``service_descriptor`` by ``servicer``'s same-named methods."""
    handlers = {}
    for method in service_descriptor.methods:
        fn = getattr(servicer, method.name)
        parse = _parser(message_factory.GetMessageClass(method.input_type))
        make = (grpc.unary_stream_rpc_method_handler if method.server_streaming
                else grpc.unary_unary_rpc_method_handler)
        handlers[method.name] = make(fn, request_deserializer=parse,
                                     response_serializer=_serialize)
    return grpc.method_handlers_generic_handler(service_descriptor.full_name, handlers)


class UnknownMethods(grpc.GenericRpcHandler):
    """Registered last: any method no other handler serves is UNIMPLEMENTED, counted."""

    def service(self, handler_call_details):
        method = handler_call_details.method or ""

        def reject(_requests, context):
            call = Call("unknown", context)
            err = ServiceError(grpc.StatusCode.UNIMPLEMENTED, errors.UNIMPLEMENTED,
                               f"no method {errors.clip(method, 160)} on this server",
                               metadata={"method": method})
            call.abort(call.error(err))

        return grpc.stream_stream_rpc_method_handler(reject)
