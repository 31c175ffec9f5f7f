"""tif-server as a child process: loopback, a free port, a temporary data directory, ended
by its own process id (never by name)."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import threading
from typing import List, Optional


class ServerProcess:
    def __init__(self, binary: str, extra_flags: Optional[List[str]] = None) -> None:
        self.data_dir = tempfile.mkdtemp(prefix="tif-foreign-")
        self.process = subprocess.Popen(
            [binary, "--host=127.0.0.1", "--grpc_port=0", "--http_port=-1",
             "--metrics_port=-1", "--shutdown_grace_s=1", f"--data_dir={self.data_dir}",
             *(extra_flags or [])],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.port: Optional[int] = None
        self.log: List[str] = []
        for line in self.process.stdout:
            self.log.append(line)
            m = re.search(r"listening on 127\.0\.0\.1:(\d+) \(gRPC", line)
            if m:
                self.port = int(m.group(1))
            if "tif-server: serving" in line:
                break
        if self.port is None:
            self.close()
            raise RuntimeError("tif-server did not start:\n" + "".join(self.log))
        # keep draining its output so that it never blocks on a full pipe
        self._drain = threading.Thread(target=self._read_rest, daemon=True)
        self._drain.start()

    def _read_rest(self) -> None:
        for line in self.process.stdout:
            if len(self.log) < 2000:
                self.log.append(line)

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()   # this process only, by its own pid
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=20)
        shutil.rmtree(self.data_dir, ignore_errors=True)
