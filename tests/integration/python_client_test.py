#!/usr/bin/python3
"""Runs client/python/tif_example_client.py against a real tif-server on loopback.

Usage: python_client_test.py TIF_SERVER_BINARY SOURCE_DIR PYTHON_STUBS_DIR
"""
import os
import re
import signal
import subprocess
import sys
import tempfile
import time


def start_server(binary, data_dir):
    server = subprocess.Popen(
        [binary, "--host=127.0.0.1", "--grpc_port=0", "--http_port=-1", "--metrics_port=-1",
         "--data_dir=" + data_dir],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 20
    output = ""
    while time.time() < deadline:
        line = server.stdout.readline()
        if not line:
            break
        output += line
        m = re.search(r"listening on 127\.0\.0\.1:(\d+) \(gRPC", line)
        if m:
            return server, int(m.group(1))
    server.kill()
    raise RuntimeError("tif-server did not start:\n" + output)


def main():
    binary, source_dir, stubs = sys.argv[1:4]
    with tempfile.TemporaryDirectory() as data_dir:
        server, port = start_server(binary, data_dir)
        try:
            env = dict(os.environ, PYTHONPATH=stubs)
            example = os.path.join(source_dir, "client", "python", "tif_example_client.py")
            result = subprocess.run([sys.executable, example, "--server", f"127.0.0.1:{port}"],
                                    env=env, capture_output=True, text=True, timeout=300)
            print(result.stdout, end="")
            print(result.stderr, end="", file=sys.stderr)
            if result.returncode != 0:
                print(f"the example client exited with {result.returncode}", file=sys.stderr)
                return 1
            # The fitted detector was persisted by the server it talked to.
            stored = os.path.join(data_dir, "swarms", "python-example", "drone_0.tifm")
            if not os.path.exists(stored):
                print(f"no detector stored at {stored}", file=sys.stderr)
                return 1
        finally:
            server.send_signal(signal.SIGTERM)
            try:
                server.wait(timeout=15)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()
        if server.returncode != 0:
            print(f"tif-server exited with {server.returncode} on SIGTERM", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
