#!/usr/bin/python3
"""The OpenAPI document of the REST API (proto/openapi/tif_v1.yaml) against a real tif-server:
it is what the proto gives (regenerated and compared), every route and every status it declares
is exercised, and every answer validates against the schema it declares for that status.

    openapi_test.py <source dir> <bin dir> <python dir (build/python)>
"""
import http.client
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import urllib.parse

import jsonschema
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from tif_server_process import TifServer  # noqa: E402

ALPHA = "alpha-token-0123456789"
BETA = "beta-token-0123456789ab"
OPERATOR = "operator-token-0123456789"


def baseline_frames(episodes=6, steps=80):
    """FitBatch frames of three drones flying abreast, seen by drone 0."""
    frames = []
    rng = random.Random(7)
    for e in range(episodes):
        heading = rng.uniform(0, 2 * math.pi)
        vx, vy = math.cos(heading), math.sin(heading)
        for t in range(steps):
            states = [[vx * t * 0.1 - vy * 2 * j + rng.gauss(0, 0.02),
                       vy * t * 0.1 + vx * 2 * j + rng.gauss(0, 0.02), vx, vy] for j in range(3)]
            frames.append({"episode": e, "frame": {
                "step": str(t), "own": states[0],
                "messages": [{"sender": j, "values": states[j]} for j in (1, 2)]}})
    return frames


def frame(step=0):
    return {"step": str(step), "own": [0, 0, 1, 0],
            "messages": [{"sender": 1, "values": [0, 2, 1, 0]},
                         {"sender": 2, "values": [0, 4, 1, 0]}]}


def start_server(bin_dir, work):
    with open(os.path.join(work, "tokens"), "w") as f:
        f.write(f"alpha {ALPHA}\nbeta {BETA}\n* {OPERATOR}\n")
    return TifServer(bin_dir, "--http_port=0", "--auth_token_file=" + os.path.join(work, "tokens"))


def main():
    source, bin_dir, python_dir = sys.argv[1:4]
    document = os.path.join(source, "proto", "openapi", "tif_v1.yaml")
    generator = os.path.join(source, "proto", "openapi", "generate_openapi.py")
    if subprocess.run([sys.executable, generator, python_dir, "--check", document]).returncode:
        return 1
    with open(document) as f:
        doc = yaml.safe_load(f)
    resolver = jsonschema.RefResolver.from_schema(doc)
    declared = {(path, method.upper(), status)
                for path, item in doc["paths"].items()
                for method, op in item.items()
                for status in op["responses"] if status != "default"}
    seen = set()
    problems = []

    with tempfile.TemporaryDirectory() as work:
        server = start_server(bin_dir, work)
        rest_port = server.ports["REST"]
        try:
            def call(template, method, status, path, body=None, token=ALPHA, query=""):
                conn = http.client.HTTPConnection("127.0.0.1", rest_port, timeout=60)
                headers = {"Content-Type": "application/json"}
                if token:
                    headers["Authorization"] = "Bearer " + token
                payload = body if isinstance(body, (str, type(None))) else json.dumps(body)
                conn.request(method, path + query, body=payload, headers=headers)
                answer = conn.getresponse()
                text = answer.read().decode()
                conn.close()
                where = f"{method} {path}{query}"
                if str(answer.status) != status:
                    problems.append(f"{where}: answered {answer.status}, the case expects "
                                    f"{status}: {text[:300]}")
                    return None
                responses = doc["paths"][template][method.lower()]["responses"]
                declared_answer = responses.get(status, responses["default"])
                schema = declared_answer.get("content", {}).get("application/json", {}) \
                    .get("schema")
                seen.add((template, method, status))
                if schema is None:
                    return None
                try:
                    value = json.loads(text)
                    jsonschema.Draft7Validator(schema, resolver=resolver).validate(value)
                except (ValueError, jsonschema.ValidationError) as e:
                    problems.append(f"{where} {status}: the answer does not validate: {e}")
                    return None
                return value

            spec = {"schema": {"messageSize": 4, "positionOffset": 0, "velocityOffset": 2,
                               "dt": 0.1}}
            fit = "/v1/swarms/{swarm}/agents/{agent}:fit"
            batch = {"spec": spec, "frames": baseline_frames()}
            for agent in ("drone_0", "drone_1", "drone_2"):
                call(fit, "POST", "200", f"/v1/swarms/alpha/agents/{agent}:fit", batch)
            call(fit, "POST", "400", "/v1/swarms/alpha/agents/drone_9:fit",
                 {"spec": {"kind": "nope", **spec}, "frames": batch["frames"][:10]})
            call(fit, "POST", "401", "/v1/swarms/alpha/agents/drone_9:fit", batch, token=None)
            call(fit, "POST", "403", "/v1/swarms/alpha/agents/drone_9:fit", batch, token=BETA)

            # Every agent route: 200, 400 (a bad id in the path), 401, 403, 404 (never fitted).
            agent_routes = [
                ("/v1/swarms/{swarm}/agents/{agent}:score", "POST", {"frame": frame(5)}),
                ("/v1/swarms/{swarm}/agents/{agent}:filter", "POST", {"frame": frame(5)}),
                ("/v1/swarms/{swarm}/agents/{agent}:reset", "POST", {}),
                ("/v1/swarms/{swarm}/agents/{agent}", "GET", None),
            ]
            for template, method, body in agent_routes:
                path = template.replace("{swarm}", "alpha")
                call(template, method, "200", path.replace("{agent}", "drone_0"), body)
                call(template, method, "400", path.replace("{agent}", "bad*id"), body)
                call(template, method, "401", path.replace("{agent}", "drone_0"), body,
                     token=None)
                call(template, method, "403", path.replace("{agent}", "drone_0"), body,
                     token=BETA)
                call(template, method, "404", path.replace("{agent}", "nobody"), body)
            stream = "/v1/swarms/{swarm}:streamStep"
            step = {"reset": True, "frames": [{"agent": "drone_1", "frame": frame(0)}]}
            call(stream, "POST", "200", "/v1/swarms/alpha:streamStep", step)
            call(stream, "POST", "400", "/v1/swarms/alpha:streamStep", "{not json")
            call(stream, "POST", "401", "/v1/swarms/alpha:streamStep", step, token=None)
            call(stream, "POST", "403", "/v1/swarms/alpha:streamStep", step, token=BETA)
            call(stream, "POST", "404", "/v1/swarms/alpha:streamStep",
                 {"frames": [{"agent": "nobody", "frame": frame(0)}]})

            lists = "/v1/swarms/{swarm}/agents"
            page = call(lists, "GET", "200", "/v1/swarms/alpha/agents", query="?pageSize=2")
            if page is None or len(page.get("detectors", [])) != 2 or \
                    "nextPageToken" not in page:
                problems.append(f"the first page of 3 detectors by 2 is wrong: {page}")
            else:
                rest = call(lists, "GET", "200", "/v1/swarms/alpha/agents",
                            query="?pageSize=2&pageToken=" +
                            urllib.parse.quote(page["nextPageToken"]))
                if rest is None or [d["agent"] for d in rest.get("detectors", [])] != ["drone_2"]:
                    problems.append(f"the second page is wrong: {rest}")
            call(lists, "GET", "400", "/v1/swarms/alpha/agents", query="?pageSize=-1")
            call(lists, "GET", "401", "/v1/swarms/alpha/agents", token=None)
            call(lists, "GET", "403", "/v1/swarms/alpha/agents", token=BETA)
            every = "/v1/detectors"
            call(every, "GET", "200", "/v1/detectors", token=OPERATOR)
            call(every, "GET", "200", "/v1/detectors", query="?parent=swarms/alpha")
            call(every, "GET", "400", "/v1/detectors", query="?parent=fleets/alpha",
                 token=OPERATOR)
            call(every, "GET", "401", "/v1/detectors", token=None)
            call(every, "GET", "403", "/v1/detectors")  # every swarm needs the operator token
            call("/healthz", "GET", "200", "/healthz", token=None)

            # Delete last: 200 removes drone_2, which is then 404.
            agent = "/v1/swarms/{swarm}/agents/{agent}"
            call(agent, "DELETE", "400", "/v1/swarms/alpha/agents/bad*id")
            call(agent, "DELETE", "401", "/v1/swarms/alpha/agents/drone_2", token=None)
            call(agent, "DELETE", "403", "/v1/swarms/alpha/agents/drone_2", token=BETA)
            call(agent, "DELETE", "200", "/v1/swarms/alpha/agents/drone_2")
            call(agent, "DELETE", "404", "/v1/swarms/alpha/agents/nobody")
        finally:
            server.close()

    for missing in sorted(declared - seen):
        problems.append(f"declared but not exercised: {missing[1]} {missing[0]} {missing[2]}")
    for p in problems:
        print(p)
    print(f"{len(seen)} of {len(declared)} declared (route, method, status) answers exercised "
          f"and validated; {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
