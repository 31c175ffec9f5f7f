#!/usr/bin/python3
"""v1 stays wire-compatible: every earlier release of proto/tif/v1/trust_service.proto kept in
tests/integration/api_history/ is compared field by field with today's (no message or field gone,
renumbered, retyped or renamed), and a client built from each of them (stubs generated from that
proto) runs its calls against today's tif-server: fit, stream, score, get, list, delete.

    api_compat_test.py <source dir> <bin dir>
"""
import glob
import os
import shutil
import subprocess
import sys
import tempfile

from google.protobuf import descriptor_pb2

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from tif_server_process import TifServer  # noqa: E402

GOOGLEAPIS = os.environ.get("TIF_GOOGLEAPIS_DIR",
                            "/usr/share/gocode/src/github.com/gogo/googleapis")

# What a client of that release does, against today's server (argv: address).
OLD_CLIENT = r'''
import math, sys
import grpc
from tif.v1 import trust_service_pb2 as pb
from tif.v1 import trust_service_pb2_grpc as pb_grpc

def frame(t, heading, spoof=0.0):
    vx, vy = math.cos(heading), math.sin(heading)
    s = [[vx * t * 0.1 - vy * 2 * j, vy * t * 0.1 + vx * 2 * j, vx, vy] for j in range(3)]
    s[2][0] += spoof
    return pb.Frame(step=t, own=s[0],
                    messages=[pb.AgentMessage(sender=j, values=s[j]) for j in (1, 2)])

channel = grpc.insecure_channel(sys.argv[1])
stub = pb_grpc.TrustServiceStub(channel)
spec = pb.DetectorSpec(schema=pb.MessageSchema(message_size=4, position_offset=0,
                                               velocity_offset=2, dt=0.1))
def fit_requests(agent):
    yield pb.FitRequest(header=pb.FitHeader(swarm="old", agent=agent, spec=spec))
    for e in range(6):
        for t in range(80):
            yield pb.FitRequest(frame=pb.BaselineFrame(episode=e, frame=frame(t, 0.3 * e)))
for agent in ("a", "b"):
    d = stub.Fit(fit_requests(agent), timeout=60)
    assert d.name == "swarms/old/agents/" + agent and d.baseline_vectors > 0, d
requests = [pb.StreamFilterRequest(swarm="old", reset=(t == 0),
                                   frames=[pb.AgentFrame(agent="a",
                                                         frame=frame(t, 1.0, 4.0 if t >= 40 else 0))])
            for t in range(60)]
untrusted_at_40 = None
for t, response in enumerate(stub.StreamFilter(iter(requests), timeout=60)):
    verdicts = {v.sender: v for v in response.results[0].verdicts}
    if t == 40:
        untrusted_at_40 = not verdicts[2].trusted
assert untrusted_at_40, "the shifted message was trusted"
score = stub.Score(pb.ScoreRequest(swarm="old", agent="b", frame=frame(0, 1.0)), timeout=10)
assert len(score.verdicts) == 2
got = stub.GetDetector(pb.GetDetectorRequest(swarm="old", agent="a"), timeout=10)
assert got.agent == "a"
listed = stub.ListDetectors(pb.ListDetectorsRequest(swarm="old"), timeout=10)
assert [d.agent for d in listed.detectors] == ["a", "b"], listed
stub.DeleteDetector(pb.DeleteDetectorRequest(swarm="old", agent="b"), timeout=10)
try:
    stub.GetDetector(pb.GetDetectorRequest(swarm="old", agent="b"), timeout=10)
    raise AssertionError("a deleted detector was still served")
except grpc.RpcError as e:
    assert e.code() == grpc.StatusCode.FAILED_PRECONDITION, e
try:
    stub.GetDetector(pb.GetDetectorRequest(swarm="old", agent="x y"), timeout=10)
    raise AssertionError("a bad id was accepted")
except grpc.RpcError as e:
    assert e.code() == grpc.StatusCode.INVALID_ARGUMENT, e
stub.ResetAgent(pb.ResetAgentRequest(swarm="old", agent="a"), timeout=10)
print("old client ok")
'''


def fields_of(proto_path, work):
    """{message: {number: (name, type, label, type_name)}} of a trust_service.proto."""
    d = tempfile.mkdtemp(dir=work)
    os.makedirs(os.path.join(d, "tif", "v1"))
    shutil.copy(proto_path, os.path.join(d, "tif", "v1", "trust_service.proto"))
    out_file = os.path.join(d, "set.pb")
    subprocess.run(["protoc", f"-I{d}", f"-I{GOOGLEAPIS}", "--include_imports",
                    f"--descriptor_set_out={out_file}", "tif/v1/trust_service.proto"], check=True)
    with open(out_file, "rb") as f:
        files = descriptor_pb2.FileDescriptorSet.FromString(f.read()).file
    main = next(f for f in files if f.name == "tif/v1/trust_service.proto")
    out = {}

    def walk(prefix, messages):
        for m in messages:
            out[prefix + m.name] = {f.number: (f.name, f.type, f.label, f.type_name)
                                    for f in m.field}
            walk(prefix + m.name + ".", m.nested_type)
    walk("", main.message_type)
    return out


def main():
    source, bin_dir = sys.argv[1:3]
    history = sorted(glob.glob(os.path.join(source, "tests", "integration", "api_history",
                                            "*.proto")))
    if not history:
        print("no earlier protos in tests/integration/api_history", file=sys.stderr)
        return 1
    problems = []
    with tempfile.TemporaryDirectory() as work:
        today = fields_of(os.path.join(source, "proto", "tif", "v1", "trust_service.proto"), work)
        for old_path in history:
            name = os.path.basename(old_path)
            for message, fields in fields_of(old_path, work).items():
                if message not in today:
                    problems.append(f"{name}: message {message} is gone")
                    continue
                for number, (field, *shape) in fields.items():
                    now = today[message].get(number)
                    if now is None:
                        problems.append(f"{name}: {message}.{field} (= {number}) is gone")
                    elif list(now[1:]) != shape:
                        problems.append(f"{name}: {message}.{field} (= {number}) changed type")
                    elif now[0] != field:
                        problems.append(f"{name}: {message}.{field} (= {number}) was renamed "
                                        f"{now[0]} (the JSON mapping uses names)")
        server = TifServer(bin_dir)
        try:
            port = server.ports["gRPC"]
            for old_path in history:
                name = os.path.basename(old_path)
                stubs = tempfile.mkdtemp(dir=work)
                os.makedirs(os.path.join(stubs, "proto", "tif", "v1"))
                shutil.copy(old_path, os.path.join(stubs, "proto", "tif", "v1",
                                                   "trust_service.proto"))
                plugin = shutil.which("grpc_python_plugin")
                subprocess.run(["protoc", f"-I{stubs}/proto", f"-I{GOOGLEAPIS}",
                                f"--python_out={stubs}", f"--grpc_out={stubs}",
                                f"--plugin=protoc-gen-grpc={plugin}",
                                "tif/v1/trust_service.proto"], check=True)
                if "google/api" in open(old_path).read():
                    subprocess.run(["protoc", f"-I{GOOGLEAPIS}", f"--python_out={stubs}",
                                    "google/api/annotations.proto", "google/api/http.proto"],
                                   check=True)
                run = subprocess.run([sys.executable, "-c", OLD_CLIENT, f"127.0.0.1:{port}"],
                                     env=dict(os.environ, PYTHONPATH=stubs),
                                     capture_output=True, text=True, timeout=120)
                # Each release's client on its own swarm state: delete what it fitted.
                if run.returncode != 0:
                    problems.append(f"a client built from {name} failed against today's "
                                    f"server:\n{run.stdout}{run.stderr}")
                else:
                    print(f"{name}: {run.stdout.strip()}")
                subprocess.run([sys.executable, "-c",
                                "import sys, grpc\n"
                                "from tif.v1 import trust_service_pb2 as pb, "
                                "trust_service_pb2_grpc as g\n"
                                "s = g.TrustServiceStub(grpc.insecure_channel(sys.argv[1]))\n"
                                "s.DeleteDetector(pb.DeleteDetectorRequest(swarm='old', "
                                "agent='a'))\n", f"127.0.0.1:{port}"],
                               env=dict(os.environ, PYTHONPATH=stubs), check=False)
        finally:
            server.close()
    for p in problems:
        print(p)
    print(f"{len(history)} earlier releases compared and run; {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
