"""Offline unit tests of tif_trust (no server): `/usr/bin/python3 -m pytest client/python/tests`.

The package under test is $TIF_PYTHON_DIR/tif_trust when set (ctest: build/python, which the
CMake build assembles), else this checkout's tif_trust with its stubs generated into a
temporary directory (protoc and grpc_python_plugin from Debian, as the package build does).
"""
import atexit
import os
import pathlib
import shutil
import sys
import tempfile

PACKAGE_SOURCE = pathlib.Path(__file__).resolve().parent.parent


def _package_dir() -> pathlib.Path:
    given = os.environ.get("TIF_PYTHON_DIR")
    if given:
        return pathlib.Path(given).resolve()
    work = pathlib.Path(tempfile.mkdtemp(prefix="tif_trust_test_"))
    atexit.register(shutil.rmtree, work, True)
    shutil.copytree(PACKAGE_SOURCE / "tif_trust", work / "tif_trust")
    sys.path.insert(0, str(PACKAGE_SOURCE))
    import generate_stubs
    generate_stubs.generate(work / "tif_trust", generate_stubs.DEFAULT_PROTO_DIR,
                            pathlib.Path(os.environ.get("TIF_GOOGLEAPIS_DIR",
                                                        generate_stubs.DEFAULT_GOOGLEAPIS_DIR)))
    return work


PACKAGE_DIR = _package_dir()
sys.path.insert(0, str(PACKAGE_DIR))
import tif_trust  # noqa: E402

# Not a stale copy from elsewhere on the path (the source tree has no stubs; an installed one
# may be older).
assert pathlib.Path(tif_trust.__file__).resolve().parent == PACKAGE_DIR / "tif_trust", \
    tif_trust.__file__
