#!/usr/bin/python3
"""Streaming throughput of the Python package (tif_trust) beside the C++ client, on the same
server and the same flight: a swarm of N drones (default 10, 90 messages a step) flying abreast,
one StreamFilter request per swarm step, answered before the next is sent (a simulator's loop).

    bench/python_stream_bench.py [--drones 10] [--seconds 5] [--repetitions 3]

Run from the repository root after scripts/build. Prints a table of messages per second per
repetition and the medians: the package (numpy in, StepResult out), the same lock-step stream
with pre-built requests (what Python's gRPC alone allows), and the C++ client (tif-flight
--replay, the evaluation's own filter arm).
"""
import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "build", "python"))

import numpy as np  # noqa: E402

from tif_trust import TrustClient, detector_spec  # noqa: E402


def flight(n, steps, seed):
    rng = np.random.default_rng(seed)
    heading = rng.uniform(0, 2 * math.pi)
    v = np.array([math.cos(heading), math.sin(heading)])
    across = np.array([-v[1], v[0]])
    inbox = np.zeros((steps, n, n, 4))
    for t in range(steps):
        for j in range(n):
            inbox[t, :, j] = np.concatenate([v * t * 0.1 + 2.0 * j * across, v]) + \
                rng.normal(0, 0.02, 4)
    return inbox


def start_server():
    server = subprocess.Popen(
        [os.path.join(ROOT, "build", "bin", "tif-server"), "--host=127.0.0.1", "--grpc_port=0",
         "--http_port=-1", "--metrics_port=-1", "--shutdown_grace_s=1"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for line in server.stdout:
        m = re.search(r"listening on 127\.0\.0\.1:(\d+) \(gRPC", line)
        if m:
            port = int(m.group(1))
        if "tif-server: serving" in line:
            return server, f"127.0.0.1:{port}"
    raise RuntimeError("tif-server did not start")


def package_rate(client, swarm, test, seconds):
    steps = 0
    started = time.perf_counter()
    with client.stream(swarm) as stream:
        while time.perf_counter() - started < seconds:
            stream.reset()
            for t in range(test.shape[0]):
                stream.step(test[t])
                steps += 1
    n = test.shape[1]
    return steps * n * (n - 1) / (time.perf_counter() - started)


def bare_grpc_rate(client, swarm, test, seconds):
    """The same lock-step stream with requests built once, outside the clock, and responses not
    decoded: what Python's gRPC alone allows, the package's conversions taken out."""
    with client.stream(swarm) as stream:
        requests = []
        for t in range(test.shape[0]):
            requests.append(stream.request_for(test[t]))
            stream._step += 1
        steps = 0
        started = time.perf_counter()
        while time.perf_counter() - started < seconds:
            for request in requests:
                stream._exchange(request)
                steps += 1
    n = test.shape[1]
    return steps * n * (n - 1) / (time.perf_counter() - started)


def cpp_rate(address, flight_json, swarm, seconds):
    out = subprocess.run([os.path.join(ROOT, "build", "bin", "tif-flight"), "--server", address,
                          "--swarm", swarm, "--replay", flight_json, "--seconds", str(seconds)],
                         capture_output=True, text=True, check=True).stdout
    return float(re.search(r"([0-9.]+) messages/s", out).group(1))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--repetitions", type=int, default=3)
    args = parser.parse_args()
    n = args.drones
    baseline = [flight(n, 200, seed) for seed in range(8)]
    test = flight(n, 200, 99)
    server, address = start_server()
    rows = []
    try:
        with tempfile.TemporaryDirectory() as d:
            flight_json = os.path.join(d, "flight.json")
            with open(flight_json, "w") as f:
                json.dump({"baseline": [b.tolist() for b in baseline],
                           "flight": test.tolist()}, f)
            with TrustClient(address, stream_timeout=600) as client:
                print(f"fitting {n} drones ...", flush=True)
                client.fit_swarm("py", baseline, detector_spec())
                for r in range(args.repetitions):
                    row = (package_rate(client, "py", test, args.seconds),
                           bare_grpc_rate(client, "py", test, args.seconds),
                           cpp_rate(address, flight_json, f"cpp{r}", args.seconds))
                    rows.append(row)
                    print(f"repetition {r + 1}: package {row[0]:,.0f}, bare grpc {row[1]:,.0f}, "
                          f"C++ client {row[2]:,.0f} messages/s", flush=True)
    finally:
        server.terminate()
        server.wait(timeout=20)
    medians = [statistics.median(c) for c in zip(*rows)]
    print(f"\n| {n} drones, messages/s | package (tif_trust) | bare Python gRPC | C++ client |")
    print("|---|---|---|---|")
    for r, row in enumerate(rows):
        print(f"| repetition {r + 1} | {row[0]:,.0f} | {row[1]:,.0f} | {row[2]:,.0f} |")
    print(f"| median | {medians[0]:,.0f} | {medians[1]:,.0f} | {medians[2]:,.0f} |")
    print(f"package / C++ client: {medians[0] / medians[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
