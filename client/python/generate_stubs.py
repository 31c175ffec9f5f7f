#!/usr/bin/python3
"""Generates the Python stubs of the trust service into tif_trust/_proto, from proto/ and
Google's API protos, with Debian's protoc and grpc_python_plugin (python3-grpc-tools is too old
for protobuf 3.21). The package build runs it (stub_build.py, named in pyproject.toml), and the
CMake build runs it for the test suite, so the stubs are never older than the proto.

    generate_stubs.py --out <package dir> [--proto_dir DIR] [--googleapis_dir DIR]

The generated modules import each other as top-level packages (tif.v1, google.api,
google.rpc); they are rewritten to import from tif_trust._proto, so the package does not install
top-level `google.api` / `google.rpc` packages that would collide with googleapis-common-protos.
"""
import argparse
import os
import pathlib
import re
import shutil
import subprocess
import sys

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_PROTO_DIR = HERE.parent.parent / "proto"
DEFAULT_GOOGLEAPIS_DIR = pathlib.Path("/usr/share/gocode/src/github.com/gogo/googleapis")
SERVICE_PROTO = "tif/v1/trust_service.proto"
GOOGLE_PROTOS = ["google/api/http.proto", "google/api/annotations.proto",
                 "google/rpc/status.proto", "google/rpc/error_details.proto"]
REWRITE = re.compile(r"^from (tif\.v1|google\.api|google\.rpc) import ", re.M)


def generate(out_package: pathlib.Path, proto_dir: pathlib.Path,
             googleapis_dir: pathlib.Path) -> None:
    for path, what in ((proto_dir / SERVICE_PROTO, "the service proto"),
                       (googleapis_dir / GOOGLE_PROTOS[0], "Google's API protos "
                        "(Debian: golang-github-gogo-googleapis-dev)")):
        if not path.exists():
            raise SystemExit(f"generate_stubs: {what} not found at {path}")
    protoc = shutil.which("protoc")
    plugin = shutil.which("grpc_python_plugin")
    if protoc is None or plugin is None:
        raise SystemExit("generate_stubs: protoc and grpc_python_plugin are needed "
                         "(Debian: protobuf-compiler, protobuf-compiler-grpc)")
    out = out_package / "_proto"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    subprocess.run([protoc, f"-I{proto_dir}", f"-I{googleapis_dir}", f"--python_out={out}",
                    f"--pyi_out={out}", SERVICE_PROTO, *GOOGLE_PROTOS], check=True)
    subprocess.run([protoc, f"-I{proto_dir}", f"-I{googleapis_dir}", f"--grpc_out={out}",
                    f"--plugin=protoc-gen-grpc={plugin}", SERVICE_PROTO], check=True)
    for path in out.rglob("*"):
        if path.suffix in (".py", ".pyi"):
            text = REWRITE.sub(lambda m: f"from tif_trust._proto.{m.group(1)} import ",
                               path.read_text())
            path.write_text(text)
    for directory in [out, *[p for p in out.rglob("*") if p.is_dir()]]:
        (directory / "__init__.py").touch()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, required=True,
                        help="the tif_trust package directory to generate _proto/ into")
    parser.add_argument("--proto_dir", type=pathlib.Path,
                        default=pathlib.Path(os.environ.get("TIF_PROTO_DIR", DEFAULT_PROTO_DIR)))
    parser.add_argument("--googleapis_dir", type=pathlib.Path,
                        default=pathlib.Path(os.environ.get("TIF_GOOGLEAPIS_DIR",
                                                            DEFAULT_GOOGLEAPIS_DIR)))
    args = parser.parse_args()
    generate(args.out, args.proto_dir, args.googleapis_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
