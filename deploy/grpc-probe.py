#!/usr/bin/env python3
"""What `grpcurl` would do, for machines without it: lists the learner's services through server
reflection, calls the standard health check, and calls Status by its reflected descriptor (no
.proto file). Needs `pip install grpcio grpcio-reflection grpcio-health-checking`.

    SOAP_TOKEN=... python3 deploy/grpc-probe.py HOST:PORT

Status is called with the token of $SOAP_TOKEN when it is set (a learner with a token protects it).
"""
import json
import os
import sys

import grpc
from google.protobuf import descriptor_pool, json_format, message_factory
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase


class V1ReflectionStub:
    """The learner serves reflection v1 (as grpcurl asks first); grpcio-reflection's client
    speaks v1alpha, whose messages are the same: only the method path differs."""

    def __init__(self, channel: grpc.Channel):
        self.ServerReflectionInfo = channel.stream_stream(
            "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
            request_serializer=reflection_pb2.ServerReflectionRequest.SerializeToString,
            response_deserializer=reflection_pb2.ServerReflectionResponse.FromString,
        )


def main(target: str) -> int:
    channel = grpc.insecure_channel(target)
    db = ProtoReflectionDescriptorDatabase(channel)
    db._stub = V1ReflectionStub(channel)
    services = db.get_services()
    print("services (reflection):", ", ".join(services))
    health = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(service=""), timeout=5)
    print("health:", health_pb2.HealthCheckResponse.ServingStatus.Name(health.status))

    pool = descriptor_pool.DescriptorPool(db)
    for name in services:
        service = pool.FindServiceByName(name)
        method = next((m for m in service.methods if m.name == "Status"), None)
        if method is None:
            continue
        request_cls = message_factory.GetMessageClass(method.input_type)
        reply_cls = message_factory.GetMessageClass(method.output_type)
        call = channel.unary_unary(
            f"/{name}/Status", request_serializer=lambda m: m.SerializeToString(), response_deserializer=reply_cls.FromString
        )
        token = os.environ.get("SOAP_TOKEN")
        metadata = [("authorization", f"Bearer {token}")] if token else None
        reply = call(request_cls(), timeout=5, metadata=metadata)
        s = json_format.MessageToDict(reply)
        brief = {k: s.get(k) for k in ("runId", "algo", "env", "version", "envSteps", "updates", "finished")}
        print(f"{name}/Status:", json.dumps(brief))
        print("actors:", [(a.get("name"), a.get("transport"), a.get("connected", False)) for a in s.get("actors", [])])
        return 0 if health.status == health_pb2.HealthCheckResponse.SERVING else 1
    print("no service with a Status method", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "127.0.0.1:50051"))
