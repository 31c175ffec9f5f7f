"""The tif_trust package. `pip install ./client/python` (offline: setuptools, wheel, grpcio,
protobuf and numpy from Debian) generates the stubs from the repository's proto/ while it builds,
so they match the proto it was built from."""
import pathlib
import sys

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import generate_stubs  # noqa: E402


class BuildWithStubs(build_py):
    def run(self) -> None:
        super().run()
        package = pathlib.Path(self.build_lib) / "tif_trust"
        generate_stubs.generate(package, generate_stubs.DEFAULT_PROTO_DIR
                                if not generate_stubs.os.environ.get("TIF_PROTO_DIR")
                                else pathlib.Path(generate_stubs.os.environ["TIF_PROTO_DIR"]),
                                pathlib.Path(generate_stubs.os.environ.get(
                                    "TIF_GOOGLEAPIS_DIR", generate_stubs.DEFAULT_GOOGLEAPIS_DIR)))


setup(
    name="tif-trust",
    version="1.0.0",
    description="Client of the TIF trust service (tif-server): trust-based filtering of swarm "
                "messages for pre-trained MARL policies",
    python_requires=">=3.9",
    packages=["tif_trust"],
    package_data={"tif_trust": ["py.typed"]},
    install_requires=["grpcio>=1.51", "protobuf>=3.21", "numpy>=1.21"],
    cmdclass={"build_py": BuildWithStubs},
    zip_safe=False,
)
