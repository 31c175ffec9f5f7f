#!/usr/bin/python3
"""Checks the layering of docs/design.md ("Conventions") on the sources' #include lines:
dependencies point one way, the service core knows no transport, the transport adapters know nothing
of each other, and the client library speaks the contract without the server's internals (only
tif-client's main, which embeds a server, includes one); the server reaches nothing of the client
(what both need, such as channel security, lives in common/). And on the code itself: the service
core is the one door, so an adapter neither includes nor names TrustCore nor reaches it through an
accessor, and the service core's header hands none out.

    layering_check.py <source dir>
    layering_check.py --self-test   # each rule against a small tree that breaks it

Exits 1 listing every include or use that breaks a rule.
"""
import pathlib
import re
import sys
import tempfile

INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)

# (files, what none of them may include, why): patterns are path prefixes of the include.
TRANSPORTS = ("grpcpp/", "grpc/", "server/grpc_service.h", "server/rest_service.h",
              "server/http_server.h", "server/tls.h", "server/metrics.h", "httplib.h",
              "event2/")
# The transport adapters: they translate to and from the service core and nothing else.
ADAPTERS = ["server/grpc_service", "server/rest_service", "server/http_"]
CORE = ["server/trust_core", "server/service_core", "server/detector_store", "server/auth",
        "server/work_pool"]
RULES = [
    (["models/"], ("sim/", "proto/", "server/", "client/", "common/file_io", "common/csv",
                   "common/child_process", "common/channel_security", "tif/", "grpc", "google/",
                   "prometheus/"),
     "models/ is the numeric core: Eigen and Abseil (and common/'s thread helper), no I/O"),
    (["sim/"], ("proto/", "server/", "client/", "tif/", "grpc", "google/", "prometheus/"),
     "sim/ depends on models/ only"),
    (["common/"], ("models/", "sim/", "proto/", "server/", "client/"),
     "common/ is below every layer"),
    (["proto/"], ("server/", "client/", "sim/"), "the contract and its conversions need no server"),
    (CORE, TRANSPORTS, "the service core is transport-free"),
    (["server/grpc_service"], ("server/rest_service.h", "server/http_server.h", "httplib.h",
                               "event2/"), "the gRPC adapter knows nothing of REST"),
    (["server/rest_service", "server/http_server", "server/http_framing", "server/http_error",
      "server/metrics_http"],
     ("server/grpc_service.h", "grpcpp/", "grpc/", "server/tls.h"),
     "the REST adapter knows nothing of gRPC"),
    (["client/"], ("server/",), "the client library speaks the contract, not the server's internals"),
    (["server/"], ("client/",), "the server does not depend on the client; what both use is in common/"),
    (ADAPTERS, ("server/trust_core.h",), "adapters reach the service only through the service core"),
]
# (files, a pattern none of their code may match, why); comments do not count.
CODE_RULES = [
    (ADAPTERS, re.compile(r"\bTrustCore\b"), "names TrustCore",
     "adapters reach the service only through the service core"),
    (ADAPTERS, re.compile(r"(?:\.|->)\s*core\s*\(\s*\)"), "calls core()",
     "adapters reach the service only through the service core"),
    (["server/service_core.h"], re.compile(r"\bTrustCore\s*[&*]\s*\w+\s*\("),
     "hands out the TrustCore", "the service core is the one door: no accessor to what it guards"),
]
# Binaries may reach down further than their folder's library: (file or folder, include).
EXCEPTIONS = {("client/tif_client_main.cc", "server/embedded_server.h"),
              ("client/flight_export_main.cc", "server/embedded_server.h"),
              ("models/cli/", "common/csv.h"), ("models/cli/", "common/file_io.h")}


def code_of(text: str) -> str:
    """The text without its comments (string literals kept: a rule's name does not hide in one)."""
    return COMMENT.sub(
        lambda m: "\n" * m.group(0).count("\n") if m.group(0).startswith("/") else m.group(0), text)


COMMENT = re.compile(r'//[^\n]*|/\*.*?\*/|"(?:\\.|[^"\\\n])*"', re.S)


def sources(root: pathlib.Path):
    for top in sorted(p for p in root.iterdir() if p.is_dir()):
        if top.name.startswith(("build", ".")):  # build trees: generated code, not ours
            continue
        for path in sorted(top.glob("**/*")):
            if path.suffix in (".h", ".cc"):
                yield path


def check(root: pathlib.Path) -> tuple[int, list[str]]:
    broken = []
    checked = 0
    for path in sources(root):
        rel = path.relative_to(root).as_posix()
        text = path.read_text(errors="replace")
        for prefixes, forbidden, why in RULES:
            if not any(rel.startswith(p) for p in prefixes):
                continue
            checked += 1
            for include in INCLUDE.findall(text):
                excused = any(rel.startswith(f) and include == i for f, i in EXCEPTIONS)
                if include.startswith(forbidden) and not excused:
                    broken.append(f"{rel}: includes {include} ({why})")
        for prefixes, pattern, what, why in CODE_RULES:
            if not any(rel.startswith(p) for p in prefixes):
                continue
            checked += 1
            code = code_of(text)
            for m in pattern.finditer(code):
                line = code.count("\n", 0, m.start()) + 1
                broken.append(f"{rel}:{line}: {what} ({why})")
    # The client library's link line: the server only through the embedded server's target,
    # which only the tif-client binary links.
    cmake = (root / "client" / "CMakeLists.txt").read_text()
    for libs in re.findall(r"target_link_libraries\(tif_client\s([^)]*)\)", cmake):
        for lib in re.findall(r"tif_(?:server|grpc_adapter|rest_adapter|embedded_server)\w*", libs):
            broken.append(f"client/CMakeLists.txt: tif_client links {lib} (the client library "
                          "speaks the contract, not the server's internals)")
    return checked, broken


# (file, text, what check() must then report about it): the rules that keep the service core the
# one door and the server apart from the client, each broken once; the clean files must pass.
SELF_TEST = [
    ("server/grpc_service.cc", '#include "server/trust_core.h"\n', "includes server/trust_core.h"),
    ("server/rest_service.cc", "void F(TrustCore& c);\n", "names TrustCore"),
    ("server/http_server.cc", "auto r = service_->core().Score(x);\n", "calls core()"),
    ("server/service_core.h", "  TrustCore& core() const { return *core_; }\n", "hands out the TrustCore"),
    ("server/health_main.cc", '#include "client/channel_security.h"\n', "includes client/"),
    ("server/grpc_service.h", "// TrustCore in a comment, and core() too\n", None),
    ("server/main.cc", '#include "server/trust_core.h"\nTrustCore core;\n', None),
    ("server/embedded_server.h", '#include "server/service_host.h"\n', None),
]


def self_test() -> int:
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        (root / "client").mkdir()
        (root / "client" / "CMakeLists.txt").write_text("")
        for rel, text, _ in SELF_TEST:
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_text(text)
        _, broken = check(root)
        for rel, _, what in SELF_TEST:
            found = [b for b in broken if b.startswith(rel + ":")]
            if what is None and found:
                failures.append(f"{rel} is allowed but was reported: {found}")
            if what is not None and not any(what in b for b in found):
                failures.append(f"{rel} breaks a rule ({what}) that was not reported")
    for line in failures:
        print(line)
    print(f"self-test: {len(SELF_TEST)} cases, {len(failures)} wrong")
    return 1 if failures else 0


def main() -> int:
    if sys.argv[1] == "--self-test":
        return self_test()
    root = pathlib.Path(sys.argv[1])
    checked, broken = check(root)
    if checked == 0:
        print(f"no sources found under {root}", file=sys.stderr)
        return 1
    for line in broken:
        print(line)
    print(f"{checked} file checks, {len(broken)} includes or uses against the layering")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
