#!/usr/bin/python3
"""Checks the Kubernetes manifests of docker/k8s/ without a cluster: they parse, and what they
name exists. The StatefulSet's ports are the server's, its probes are native gRPC probes on the
gRPC port, every flag it passes is a tif-server flag; Envoy hashes on the header tif-client sends
and resolves the headless service; the Indexed Job shards with tif-client --shard over its
completion count, and the merge Job reads every shard.

Usage: k8s_check.py SOURCE_DIR BIN_DIR
"""
import glob
import os
import re
import subprocess
import sys

import yaml


def flags_of(binary):
    out = subprocess.run([binary, "--helpfull"], capture_output=True, text=True).stdout
    return set(re.findall(r"^\s+--(\w+)", out, re.M))


def flags_in(args):
    names = []
    for a in args:
        m = re.match(r"--(\w+)", a)
        if m:
            names.append(m.group(1))
    return names


def main():
    source, bin_dir = sys.argv[1:3]
    problems = []
    docs = {}
    for path in sorted(glob.glob(os.path.join(source, "docker", "k8s", "*.yaml"))):
        try:
            for d in yaml.safe_load_all(open(path)):
                if d:
                    docs[(d["kind"], d["metadata"]["name"])] = d
        except yaml.YAMLError as e:
            problems.append(f"{path}: {e}")
    server_flags = flags_of(os.path.join(bin_dir, "tif-server"))
    client_flags = flags_of(os.path.join(bin_dir, "tif-client"))
    main_cc = open(os.path.join(source, "server", "main.cc")).read()
    default_port = {name: int(v) for name, v in
                    re.findall(r"ABSL_FLAG\(int, (\w+_port), (\d+),", main_cc)}

    sts = docs.get(("StatefulSet", "tif-server"))
    headless = docs.get(("Service", "tif-server-headless"))
    if sts is None or headless is None:
        problems.append("no StatefulSet tif-server or Service tif-server-headless")
    else:
        spec = sts["spec"]
        if spec["serviceName"] != "tif-server-headless" or headless["spec"].get("clusterIP") != "None":
            problems.append("the StatefulSet's serviceName must be the headless service (clusterIP None)")
        c = spec["template"]["spec"]["containers"][0]
        ports = {p["name"]: p["containerPort"] for p in c["ports"]}
        for name, flag in (("grpc", "grpc_port"), ("http", "http_port"), ("metrics", "metrics_port")):
            if ports.get(name) != default_port.get(flag):
                problems.append(f"container port {name}={ports.get(name)}, the server's --{flag} "
                                f"default is {default_port.get(flag)}")
        for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
            p = c.get(probe, {})
            if p.get("grpc", {}).get("port") != ports.get("grpc"):
                problems.append(f"{probe} is not a gRPC probe on the gRPC port")
        for f in flags_in(c["args"]):
            if f not in server_flags:
                problems.append(f"StatefulSet passes --{f}, which tif-server does not have")
        res = c.get("resources", {})
        if not res.get("requests") or not res.get("limits"):
            problems.append("tif-server container without resource requests and limits")
        mounts = {m["name"]: m["mountPath"] for m in c["volumeMounts"]}
        claims = [t["metadata"]["name"] for t in spec.get("volumeClaimTemplates", [])]
        data_dir = c["args"][c["args"].index("--data_dir") + 1]
        if not any(mounts.get(claim) == data_dir for claim in claims):
            problems.append("--data_dir is not on a volume claim template")
        if {p["name"] for p in headless["spec"]["ports"]} != set(ports):
            problems.append("the headless service does not expose the container's ports")

    envoy_cm = docs.get(("ConfigMap", "tif-envoy"))
    if envoy_cm is None:
        problems.append("no ConfigMap tif-envoy")
    else:
        envoy = yaml.safe_load(envoy_cm["data"]["envoy.yaml"])
        cluster = envoy["static_resources"]["clusters"][0]
        if cluster["lb_policy"] != "RING_HASH":
            problems.append("Envoy does not use ring-hash balancing")
        address = cluster["load_assignment"]["endpoints"][0]["lb_endpoints"][0]["endpoint"][
            "address"]["socket_address"]
        if not address["address"].startswith("tif-server-headless."):
            problems.append("Envoy does not resolve the headless service")
        route = (envoy["static_resources"]["listeners"][0]["filter_chains"][0]["filters"][0]
                 ["typed_config"]["route_config"]["virtual_hosts"][0]["routes"][0]["route"])
        header = route["hash_policy"][0]["header"]["header_name"]
        client_h = open(os.path.join(source, "client", "trust_client.h")).read()
        m = re.search(r'kSwarmRoutingHeader\[\] = "([^"]+)"', client_h)
        if not m or m.group(1) != header:
            problems.append(f"Envoy hashes on {header}, tif-client sends "
                            f"{m.group(1) if m else 'nothing'}")

    job = docs.get(("Job", "tif-eval"))
    merge = docs.get(("Job", "tif-eval-merge"))
    if job is None or merge is None:
        problems.append("no Jobs tif-eval and tif-eval-merge")
    else:
        n = job["spec"]["completions"]
        if job["spec"].get("completionMode") != "Indexed":
            problems.append("tif-eval is not an Indexed Job")
        args = job["spec"]["template"]["spec"]["containers"][0]["args"]
        if f"--shard=$(JOB_COMPLETION_INDEX)/{n}" not in args:
            problems.append(f"tif-eval does not run --shard=$(JOB_COMPLETION_INDEX)/{n}")
        for a in args:
            m = re.match(r"--flagfile=/usr/share/tif/configs/(.+)", a)
            if m and not os.path.exists(os.path.join(source, "client", "configs", m.group(1))):
                problems.append(f"tif-eval reads {a}, not in client/configs/")
        merge_args = merge["spec"]["template"]["spec"]["containers"][0]["args"]
        for f in flags_in(args) + flags_in(merge_args):
            if f not in client_flags:
                problems.append(f"a Job passes --{f}, which tif-client does not have")
        merged = [a for a in merge_args if a.startswith("--merge=")][0][len("--merge="):].split(",")
        if merged != [f"/results/shard-{i}" for i in range(n)]:
            problems.append("the merge Job does not read every shard's output")
    for p in problems:
        print("FAIL: " + p, file=sys.stderr)
    print(f"{len(docs)} manifests checked, {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
