"""gRPC server reflection that resolves every symbol, methods included.

The stock servicer asks the descriptor pool for the file of a symbol, and the pool knows
messages, enums, services and fields but not ``package.Service.Method`` (nor enum values):
``grpcurl describe isochron.v1.TrajectoryService.Plan`` answered "Symbol not found" and ghz
could not load the service. Here a symbol the pool does not know is looked up as a member of
its parent (a service's method, an enum's value, a message's field or nested type), and the
parent's file is answered.
"""

from __future__ import annotations

from grpc_reflection.v1alpha import _base, reflection

from service import metrics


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
    """Serve reflection of ``service_names`` (and of reflection itself) on ``server``."""
    names = (*service_names, reflection.SERVICE_NAME)
    reflection._reflection_pb2_grpc.add_ServerReflectionServicer_to_server(
        ReflectionServicer(names), server)
