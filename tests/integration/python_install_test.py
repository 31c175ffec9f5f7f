#!/usr/bin/python3
"""`pip install ./client/python` in a fresh virtual environment (Debian's python3 with its system
site packages, offline: no index, no extra wheel directories; the build from pyproject.toml with
Debian's setuptools and wheel, the command of client/python/README.md "Install"), then the
quickstart of client/python/README.md, pasted as it stands, against a real tif-server: it must
print the verdicts, the spoofed message untrusted.

    python_install_test.py <source dir> <bin dir>
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from tif_server_process import TifServer  # noqa: E402


def readme_quickstart(source):
    text = open(os.path.join(source, "client", "python", "README.md")).read()
    m = re.search(r"<!-- quickstart -->\n```python\n(.*?)```", text, re.S)
    if m is None:
        raise SystemExit("client/python/README.md has no quickstart block")
    return m.group(1)


def main():
    source, bin_dir = sys.argv[1:3]
    code = readme_quickstart(source)
    example = open(os.path.join(source, "client", "python", "examples", "quickstart.py")).read()
    if code != example:
        print("the README's quickstart differs from examples/quickstart.py", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as work:
        # A copy of what the install reads (the package and proto/), so the source tree gets no
        # build directories.
        shutil.copytree(os.path.join(source, "client", "python"),
                        os.path.join(work, "client", "python"))
        shutil.copytree(os.path.join(source, "proto"), os.path.join(work, "proto"))
        venv = os.path.join(work, "venv")
        subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", venv],
                       check=True)
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("PIP_") and k != "PYTHONPATH"}
        env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
        env["PIP_CONFIG_FILE"] = os.devnull
        # The command of the README's "Install", word for word.
        pip = subprocess.run([os.path.join(venv, "bin", "python"), "-m", "pip", "install",
                              "--no-build-isolation", "--no-index", "./client/python"],
                             cwd=work, env=env, capture_output=True, text=True, timeout=600)
        if pip.returncode != 0:
            print(pip.stdout, pip.stderr, file=sys.stderr)
            return 1
        print(pip.stdout.strip().splitlines()[-1])
        if "(pyproject.toml)" not in pip.stdout:
            print("pip did not build the package from pyproject.toml", file=sys.stderr)
            return 1
        # The installed package: its metadata from pyproject.toml, its generated stubs.
        check = subprocess.run(
            [os.path.join(venv, "bin", "python"), "-c",
             "import importlib.metadata as m, tif_trust, tif_trust._proto.tif.v1."
             "trust_service_pb2_grpc; d = m.metadata('tif-trust'); "
             "print(d['Name'], d['Version'], d['Requires-Python'], tif_trust.__version__, "
             "sorted(m.requires('tif-trust')))"],
            cwd=work, env=env, capture_output=True, text=True, timeout=60)
        print(check.stdout, end="")
        if check.returncode != 0 or not check.stdout.startswith("tif-trust 1.0.0 >=3.9 1.0.0"):
            print(check.stderr, file=sys.stderr)
            return 1
        server = TifServer(bin_dir)
        try:
            port = server.ports["gRPC"]
            pasted = os.path.join(work, "pasted.py")
            with open(pasted, "w") as f:
                f.write(code)
            run = subprocess.run([os.path.join(venv, "bin", "python"), pasted], cwd=work,
                                 env=dict(env, TIF_ADDRESS=f"127.0.0.1:{port}"),
                                 capture_output=True, text=True, timeout=300)
        finally:
            server.close()
        print(run.stdout, end="")
        if run.returncode != 0:
            print(run.stderr, file=sys.stderr)
            return 1
        if "step 60: drone 0 trusts drone 2: False" not in run.stdout or \
                "step 59: drone 0 trusts drone 2: True" not in run.stdout:
            print("the quickstart did not print the expected verdicts", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
