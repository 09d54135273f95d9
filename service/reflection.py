"""gRPC server reflection that resolves every symbol, methods included.

The stock servicer asks the descriptor pool for the file of a symbol, and the pool knows
messages, enums, services and fields but not ``package.Service.Method`` (nor enum values):
``grpcurl describe isochron.v1.TrajectoryService.Plan`` answered "Symbol not found" and ghz
could not load the service. Here a symbol the pool does not know is looked up as a member of
its parent (a service's method, an enum's value, a message's field or nested type), and the
parent's file is answered.

It answers under both names of the protocol: ``grpc.reflection.v1alpha.ServerReflection``
(the one ``grpcio-reflection`` ships) and ``grpc.reflection.v1.ServerReflection``, the
stable one that grpcurl and other clients try first (they fell back after an UNIMPLEMENTED
call, and a log line, each time). The two versions' messages are the same fields with the
same numbers, so one servicer, reading and writing v1alpha messages, answers both.
"""

from __future__ import annotations

import grpc
from grpc_reflection.v1alpha import _base, reflection
from grpc_reflection.v1alpha import reflection_pb2 as _messages

from service import metrics

#: the stable name of the reflection service (``grpc/reflection/v1/reflection.proto``)
V1_SERVICE_NAME = "grpc.reflection.v1.ServerReflection"


class ReflectionServicer(reflection.ReflectionServicer):
    def ServerReflectionInfo(self, request_iterator, context):  # noqa: N802 - gRPC's name
        with metrics.counted("ServerReflectionInfo", context):
            yield from super().ServerReflectionInfo(request_iterator, context)

    def _file_containing_symbol(self, request, fully_qualified_name):
        response = super()._file_containing_symbol(request, fully_qualified_name)
        if not response.HasField("error_response") or "." not in fully_qualified_name:
            return response
        parent, _, member = fully_qualified_name.rpartition(".")
        for find, has in (
            (self._pool.FindServiceByName, lambda d: member in d.methods_by_name),
            (self._pool.FindMessageTypeByName,
             lambda d: member in d.fields_by_name or member in d.nested_types_by_name
             or member in d.enum_types_by_name),
            (self._pool.FindEnumTypeByName, lambda d: member in d.values_by_name),
        ):
            try:
                descriptor = find(parent)
            except KeyError:
                continue
            if has(descriptor):
                return _base._file_descriptor_response(descriptor.file, request)
        return response


def enable(server, service_names) -> None:
    """Serve reflection of ``service_names`` (and of reflection itself) on ``server``, as
    v1alpha and as v1."""
    names = (*service_names, reflection.SERVICE_NAME)
    servicer = ReflectionServicer(names)
    reflection._reflection_pb2_grpc.add_ServerReflectionServicer_to_server(servicer, server)
    server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler(V1_SERVICE_NAME, {
        "ServerReflectionInfo": grpc.stream_stream_rpc_method_handler(
            servicer.ServerReflectionInfo,
            request_deserializer=_messages.ServerReflectionRequest.FromString,
            response_serializer=_messages.ServerReflectionResponse.SerializeToString)}),))
