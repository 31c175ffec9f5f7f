"""The build step of pyproject.toml ([tool.setuptools.cmdclass]): build_py, then the gRPC stubs
generated into the built package's _proto/ by generate_stubs.py. TIF_PROTO_DIR and
TIF_GOOGLEAPIS_DIR override where the protos are read from (default: this checkout's proto/ and
Debian's golang-github-gogo-googleapis-dev)."""
import os
import pathlib
import sys

from setuptools.command.build_py import build_py

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import generate_stubs  # noqa: E402


class BuildPyWithStubs(build_py):
    def run(self) -> None:
        super().run()
        proto_dir = pathlib.Path(os.environ.get("TIF_PROTO_DIR", generate_stubs.DEFAULT_PROTO_DIR))
        googleapis_dir = pathlib.Path(os.environ.get("TIF_GOOGLEAPIS_DIR",
                                                     generate_stubs.DEFAULT_GOOGLEAPIS_DIR))
        generate_stubs.generate(pathlib.Path(self.build_lib) / "tif_trust", proto_dir,
                                googleapis_dir)
