#!/usr/bin/python3
"""Generates the OpenAPI 3 document of tif-server's REST API (proto/openapi/tif_v1.yaml) from the
service proto: the routes from its google.api.http annotations (plus the two REST-only ones, :fit
and /healthz), the schemas from its messages in the protobuf JSON mapping (lowerCamelCase names,
64-bit integers as strings, non-finite doubles as "NaN" / "Infinity" / "-Infinity").

    generate_openapi.py <python dir with tif_trust (build/python)> [--check FILE | --out FILE]

--check exits 1 when FILE differs from what the proto gives (the test suite runs it, so the
document never falls behind the proto).
"""
import argparse
import re
import sys

import yaml

FIELD = None  # google.protobuf.descriptor.FieldDescriptor, set in main()

ERROR = {
    "type": "object",
    "description": "A google.rpc.Status in the protobuf JSON mapping, its code by name.",
    "properties": {
        "code": {"type": "string", "description": "canonical code, e.g. INVALID_ARGUMENT"},
        "message": {"type": "string"},
        "details": {"type": "array", "items": {
            "type": "object", "required": ["@type"],
            "description": "google.rpc.BadRequest, ResourceInfo, RetryInfo or QuotaFailure",
            "properties": {"@type": {"type": "string"}}}},
    },
    "required": ["code", "message", "details"],
    "additionalProperties": False,
}
DOUBLE = {"oneOf": [{"type": "number"},
                    {"type": "string", "enum": ["NaN", "Infinity", "-Infinity"]}]}
INT64 = {"oneOf": [{"type": "string", "pattern": "^-?[0-9]+$"}, {"type": "integer"}]}

# What each route is documented (and tested) to answer, beside 200: the codes a caller can cause.
AGENT_ERRORS = ["400", "401", "403", "404"]
LIST_ERRORS = ["400", "401", "403"]
ERROR_TEXT = {"400": "invalid request (BadRequest names the field)",
              "401": "no or unknown bearer token",
              "403": "the token does not grant this swarm",
              "404": "no detector was ever fitted for this agent (ResourceInfo names it)"}


def field_schema(f):
    t = f.type
    if t == FIELD.TYPE_MESSAGE:
        entry = f.message_type
        if entry.GetOptions().map_entry:
            return {"type": "object",
                    "additionalProperties": field_schema(entry.fields_by_name["value"])}
        schema = {"$ref": f"#/components/schemas/{entry.full_name}"}
    elif t == FIELD.TYPE_ENUM:
        schema = {"type": "string", "enum": [v.name for v in f.enum_type.values]}
    elif t in (FIELD.TYPE_DOUBLE, FIELD.TYPE_FLOAT):
        schema = dict(DOUBLE)
    elif t in (FIELD.TYPE_INT64, FIELD.TYPE_UINT64, FIELD.TYPE_SINT64, FIELD.TYPE_FIXED64,
               FIELD.TYPE_SFIXED64):
        schema = dict(INT64)
    elif t in (FIELD.TYPE_INT32, FIELD.TYPE_UINT32, FIELD.TYPE_SINT32, FIELD.TYPE_FIXED32,
               FIELD.TYPE_SFIXED32):
        schema = {"type": "integer"}
    elif t == FIELD.TYPE_BOOL:
        schema = {"type": "boolean"}
    elif t == FIELD.TYPE_STRING:
        schema = {"type": "string"}
    elif t == FIELD.TYPE_BYTES:
        schema = {"type": "string", "format": "byte"}
    else:
        raise SystemExit(f"unsupported field type {t} of {f.full_name}")
    if f.label == FIELD.LABEL_REPEATED:
        return {"type": "array", "items": schema}
    return schema


def message_schemas(descriptor, out):
    if descriptor.full_name in out or descriptor.GetOptions().map_entry:
        return
    props = {}
    out[descriptor.full_name] = {"type": "object", "properties": props,
                                 "additionalProperties": False}
    for f in descriptor.fields:
        props[f.json_name] = field_schema(f)
        if f.type == FIELD.TYPE_MESSAGE:
            message_schemas(f.message_type, out)
            if f.message_type.GetOptions().map_entry:
                value = f.message_type.fields_by_name["value"]
                if value.type == FIELD.TYPE_MESSAGE:
                    message_schemas(value.message_type, out)


def openapi_path(template):
    """A google.api.http path template as an OpenAPI path, and its path parameters."""
    template = template.replace("{name=swarms/*/agents/*}", "swarms/{swarm}/agents/{agent}")
    template = template.replace("{parent=swarms/*}", "swarms/{swarm}")
    return template, re.findall(r"\{(\w+)\}", template)


def responses(ok_schema, errors):
    out = {"200": {"description": "OK", "content": {"application/json": {"schema": ok_schema}}}}
    for code in errors:
        out[code] = {"description": ERROR_TEXT[code], "content": {"application/json": {
            "schema": {"$ref": "#/components/schemas/Error"}}}}
    out["default"] = {"description": "any other error (429 RESOURCE_EXHAUSTED with RetryInfo or "
                                     "QuotaFailure, 503, ...)",
                      "content": {"application/json": {
                          "schema": {"$ref": "#/components/schemas/Error"}}}}
    return out


def ref(descriptor):
    return {"$ref": f"#/components/schemas/{descriptor.full_name}"}


def operation(op_id, summary, params, body, ok, errors, query=()):
    op = {"operationId": op_id, "summary": summary,
          "parameters": [{"name": p, "in": "path", "required": True,
                          "schema": {"type": "string", "pattern": "^[A-Za-z0-9_.-]{1,128}$"}}
                         for p in params] +
                        [{"name": q, "in": "query", "required": False, "schema": s}
                         for q, s in query],
          "responses": responses(ok, errors)}
    if body is not None:
        op["requestBody"] = {"required": False,
                             "content": {"application/json": {"schema": body}}}
    if not op["parameters"]:
        del op["parameters"]
    return op


def build(pb, annotations_pb2):
    service = pb.DESCRIPTOR.services_by_name["TrustService"]
    schemas = {"Error": ERROR}
    paths = {}
    page_query = [("pageSize", {"type": "integer", "minimum": 0}), ("pageToken", {"type": "string"})]
    for method in service.methods:
        options = method.GetOptions()
        if not options.HasExtension(annotations_pb2.http):
            continue
        rule = options.Extensions[annotations_pb2.http]
        bindings = [rule, *rule.additional_bindings]
        message_schemas(method.input_type, schemas)
        message_schemas(method.output_type, schemas)
        for k, binding in enumerate(bindings):
            verb = binding.WhichOneof("pattern")
            path, params = openapi_path(getattr(binding, verb))
            is_list = method.name == "ListDetectors"
            query = page_query + ([("swarm", {"type": "string"}), ("parent", {"type": "string"})]
                                  if is_list and not params else [])
            body = ref(method.input_type) if binding.body == "*" else None
            ok = ref(method.output_type)
            if method.output_type.full_name in ("tif.v1.DeleteDetectorResponse",
                                                "tif.v1.ResetAgentResponse"):
                ok = {"type": "object", "additionalProperties": False}
            summary = f"{method.name} (gRPC tif.v1.TrustService/{method.name})"
            op_id = method.name + ("" if k == 0 else f"Binding{k}")
            paths.setdefault(path, {})[verb] = operation(
                op_id, summary, params, body, ok, LIST_ERRORS if is_list else AGENT_ERRORS,
                query if is_list else ())
    # The REST-only routes: a whole Fit in one body, and the health check.
    message_schemas(pb.FitBatch.DESCRIPTOR, schemas)
    message_schemas(pb.Detector.DESCRIPTOR, schemas)
    paths["/v1/swarms/{swarm}/agents/{agent}:fit"] = {"post": operation(
        "FitBatch", "Fit from one body (gRPC: the client-streaming Fit)", ["swarm", "agent"],
        ref(pb.FitBatch.DESCRIPTOR), ref(pb.Detector.DESCRIPTOR), ["400", "401", "403"])}
    paths["/healthz"] = {"get": {
        "operationId": "Health", "summary": "SERVING once every stored detector is restored",
        "responses": {
            "200": {"description": "SERVING", "content": {"application/json": {"schema": {
                "type": "object", "properties": {"status": {"type": "string",
                                                            "enum": ["SERVING"]}},
                "required": ["status"], "additionalProperties": False}}}},
            "default": {"description": "503 NOT_SERVING: starting, or shutting down"}}}}
    return {
        "openapi": "3.0.3",
        "info": {"title": "TIF trust service (REST)", "version": "v1",
                 "description": "Generated from proto/tif/v1/trust_service.proto by "
                                "proto/openapi/generate_openapi.py; do not edit."},
        "servers": [{"url": "http://127.0.0.1:8080"}],
        "components": {
            "schemas": dict(sorted(schemas.items())),
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer"}}},
        "security": [{"bearer": []}],
        "paths": dict(sorted(paths.items())),
    }


def main():
    global FIELD
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("python_dir")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--check")
    group.add_argument("--out")
    args = parser.parse_args()
    sys.path.insert(0, args.python_dir)
    from google.protobuf.descriptor import FieldDescriptor
    from tif_trust._proto.google.api import annotations_pb2
    from tif_trust._proto.tif.v1 import trust_service_pb2 as pb
    FIELD = FieldDescriptor
    class NoAliases(yaml.SafeDumper):
        def ignore_aliases(self, data):
            return True
    text = yaml.dump(build(pb, annotations_pb2), Dumper=NoAliases, sort_keys=False, width=100)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
        return 0
    with open(args.check) as f:
        if f.read() != text:
            print(f"{args.check} is not what the proto gives: run proto/openapi/generate_openapi.py "
                  f"build/python --out {args.check}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
