#!/usr/bin/python3
"""Checks the layering of DESIGN.md on the sources' #include lines: dependencies point one way,
the service core knows no transport, the transport adapters know nothing of each other, and the
client library speaks the contract without the server's internals (only tif-client's main, which
embeds a server, includes one).

    layering_check.py <source dir>

Exits 1 listing every include that breaks a rule.
"""
import pathlib
import re
import sys

INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)

# (files, what none of them may include, why): patterns are path prefixes of the include.
TRANSPORTS = ("grpcpp/", "grpc/", "server/grpc_service.h", "server/rest_service.h",
              "server/http_server.h", "server/tls.h", "server/metrics.h", "httplib.h",
              "event2/")
CORE = ["server/trust_core", "server/service_core", "server/detector_store", "server/auth",
        "server/work_pool"]
RULES = [
    (["models/"], ("sim/", "proto/", "server/", "client/", "common/file_io", "common/csv",
                   "common/child_process", "tif/", "grpc", "google/", "prometheus/"),
     "models/ is the numeric core: Eigen and Abseil (and common/'s thread helper), no I/O"),
    (["sim/"], ("proto/", "server/", "client/", "tif/", "grpc", "google/", "prometheus/"),
     "sim/ depends on models/ only"),
    (["common/"], ("models/", "sim/", "proto/", "server/", "client/"),
     "common/ is below every layer"),
    (["proto/"], ("server/", "client/", "sim/"), "the contract and its conversions need no server"),
    (CORE, TRANSPORTS, "the service core is transport-free"),
    (["server/grpc_service"], ("server/rest_service.h", "server/http_server.h", "httplib.h",
                               "event2/"), "the gRPC adapter knows nothing of REST"),
    (["server/rest_service", "server/http_server", "server/http_framing", "server/http_error"],
     ("server/grpc_service.h", "grpcpp/", "grpc/", "server/tls.h"),
     "the REST adapter knows nothing of gRPC"),
    (["client/"], ("server/",), "the client library speaks the contract, not the server's internals"),
]
# Binaries may reach down further than their folder's library: (file or folder, include).
EXCEPTIONS = {("client/tif_client_main.cc", "server/embedded_server.h"),
              ("client/flight_export_main.cc", "server/embedded_server.h"),
              ("models/cli/", "common/csv.h"), ("models/cli/", "common/file_io.h")}


def main() -> int:
    root = pathlib.Path(sys.argv[1])
    broken = []
    checked = 0
    for path in sorted(root.glob("*/**/*")):
        if path.suffix not in (".h", ".cc") or "build" in path.parts[len(root.parts):][:1]:
            continue
        rel = path.relative_to(root).as_posix()
        for prefixes, forbidden, why in RULES:
            if not any(rel.startswith(p) for p in prefixes):
                continue
            checked += 1
            for include in INCLUDE.findall(path.read_text(errors="replace")):
                excused = any(rel.startswith(f) and include == i for f, i in EXCEPTIONS)
                if include.startswith(forbidden) and not excused:
                    broken.append(f"{rel}: includes {include} ({why})")
    # The client library's link line: the server only through the embedded server's target,
    # which only the tif-client binary links.
    cmake = (root / "client" / "CMakeLists.txt").read_text()
    for libs in re.findall(r"target_link_libraries\(tif_client\s([^)]*)\)", cmake):
        for lib in re.findall(r"tif_(?:server|grpc_adapter|rest_adapter|embedded_server)\w*", libs):
            broken.append(f"client/CMakeLists.txt: tif_client links {lib} (the client library "
                          "speaks the contract, not the server's internals)")
    if checked == 0:
        print(f"no sources found under {root}", file=sys.stderr)
        return 1
    for line in broken:
        print(line)
    print(f"{checked} file checks, {len(broken)} includes against the layering")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
