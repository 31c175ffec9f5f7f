"""tif-server as a child process for the Python tests: loopback, free ports, in memory unless
flags say otherwise; the ports it printed; terminated by its own process id on close."""
import os
import re
import subprocess


class TifServer:
    def __init__(self, bin_dir, *flags):
        self.process = subprocess.Popen(
            [os.path.join(bin_dir, "tif-server"), "--host=127.0.0.1", "--grpc_port=0",
             "--http_port=-1", "--metrics_port=-1", "--shutdown_grace_s=1", *flags],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.ports = {}
        output = ""
        for line in self.process.stdout:
            output += line
            m = re.search(r"listening on 127\.0\.0\.1:(\d+) \((gRPC|REST)", line)
            if m:
                self.ports[m.group(2)] = int(m.group(1))
            if "tif-server: serving" in line:
                return
        self.process.wait(timeout=20)
        raise RuntimeError("tif-server did not start:\n" + output)

    @property
    def address(self):
        return f"127.0.0.1:{self.ports['gRPC']}"

    def close(self):
        self.process.terminate()
        self.process.wait(timeout=20)
        self.process.stdout.close()
