#!/usr/bin/python3
"""Monitoring tested for real: Prometheus and a Pushgateway (Debian's packages) on loopback, with
the scrape config of docker/prometheus/prometheus.yml pointed at loopback ports, a tif-server
with bearer tokens and a short tif-client evaluation that pushes its results. Once Prometheus has
scraped, every PromQL query of every dashboard panel (template variables substituted) must
succeed and return at least one series, and every template variable must have values.

Also checks that promtool accepts docker/'s config and the derived one, that the committed
dashboards are what dashboards/generate.py writes, and that every panel has a unit and every
rate uses $__rate_interval.

Usage: monitoring_test.py SOURCE_DIR BIN_DIR PYTHON_STUBS_DIR
"""
import glob
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request

import yaml

TOKEN = "monitoring-test-operator-token"
RATE_WINDOW = "1m"  # what $__rate_interval becomes: many 1 s scrapes


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Processes:
    """The processes this test started; only these are ever signalled."""

    def __init__(self, log_dir):
        self.started = []
        self.log_dir = log_dir

    def start(self, name, args):
        log = open(os.path.join(self.log_dir, name + ".log"), "w")
        p = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT)
        self.started.append((name, p, log))
        return p

    def log(self, name):
        with open(os.path.join(self.log_dir, name + ".log")) as f:
            return f.read()

    def stop_all(self):
        for name, p, log in reversed(self.started):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            log.close()


def get_json(url):
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


def wait_for(what, check, timeout=60):
    deadline = time.time() + timeout
    last = None
    while time.time() < deadline:
        try:
            if check():
                return
        except OSError as e:  # not listening yet
            last = e
        time.sleep(0.5)
    raise RuntimeError(f"timed out waiting for {what} ({last})")


def query(prometheus, expr):
    return get_json(f"http://{prometheus}/api/v1/query?" + urllib.parse.urlencode({"query": expr}))


def substitute(expr):
    expr = expr.replace("$__rate_interval", RATE_WINDOW)
    return re.sub(r"\$\{?(\w+)\}?", ".*", expr)  # every "All" variable matches everything


def dashboard_checks(source_dir):
    """Static rules; returns a list of problems."""
    problems = []
    gen = subprocess.run(["/usr/bin/python3", os.path.join(source_dir, "dashboards", "generate.py"),
                          "--check"], capture_output=True, text=True)
    if gen.returncode != 0:
        problems.append(gen.stderr.strip())
    for path in sorted(glob.glob(os.path.join(source_dir, "dashboards", "*.json"))):
        model = json.load(open(path))
        for p in model["panels"]:
            where = f"{os.path.basename(path)} panel '{p['title']}'"
            if not p.get("fieldConfig", {}).get("defaults", {}).get("unit"):
                problems.append(f"{where}: no unit")
            for t in p["targets"]:
                for window in re.findall(r"(?:rate|increase)\([^\[]*\[([^\]]+)\]", t["expr"]):
                    if window != "$__rate_interval":
                        problems.append(f"{where}: rate window {window}, not $__rate_interval")
    return problems


def main():
    source_dir, bin_dir, stubs = sys.argv[1:4]
    problems = dashboard_checks(source_dir)
    docker_config = os.path.join(source_dir, "docker", "prometheus", "prometheus.yml")
    check = subprocess.run(["/usr/bin/promtool", "check", "config", docker_config],
                           capture_output=True, text=True)
    if check.returncode != 0:
        problems.append("promtool rejects docker/prometheus/prometheus.yml: " + check.stdout + check.stderr)

    tmp = tempfile.mkdtemp(prefix="tif_monitoring_")
    procs = Processes(tmp)
    try:
        ports = {name: free_port() for name in ("prometheus", "pushgateway", "server_metrics",
                                                 "client_metrics")}
        # docker/'s scrape config with loopback targets and a 1 s interval.
        config = yaml.safe_load(open(docker_config))
        config["global"]["scrape_interval"] = "1s"
        targets = {"tif-server": ports["server_metrics"], "tif-client": ports["client_metrics"],
                   "pushgateway": ports["pushgateway"]}
        for job in config["scrape_configs"]:
            job["static_configs"] = [{"targets": [f"127.0.0.1:{targets[job['job_name']]}"]}]
        config_path = os.path.join(tmp, "prometheus.yml")
        with open(config_path, "w") as f:
            yaml.safe_dump(config, f)
        check = subprocess.run(["/usr/bin/promtool", "check", "config", config_path],
                               capture_output=True, text=True)
        if check.returncode != 0:
            problems.append("promtool rejects the loopback config: " + check.stdout + check.stderr)

        pushgateway = f"127.0.0.1:{ports['pushgateway']}"
        prometheus = f"127.0.0.1:{ports['prometheus']}"
        procs.start("pushgateway", ["/usr/bin/prometheus-pushgateway",
                                    f"--web.listen-address={pushgateway}"])
        procs.start("prometheus", ["/usr/bin/prometheus", f"--config.file={config_path}",
                                   f"--storage.tsdb.path={os.path.join(tmp, 'tsdb')}",
                                   f"--web.listen-address={prometheus}"])
        tokens = os.path.join(tmp, "tokens")
        with open(tokens, "w") as f:
            f.write(f"* {TOKEN}\n")
        grpc_port = free_port()
        http_port = free_port()
        procs.start("tif-server", [os.path.join(bin_dir, "tif-server"), "--host=127.0.0.1",
                                   f"--grpc_port={grpc_port}", f"--http_port={http_port}",
                                   f"--metrics_port={ports['server_metrics']}",
                                   f"--auth_token_file={tokens}"])
        wait_for("Pushgateway", lambda: urllib.request.urlopen(f"http://{pushgateway}/-/ready").status == 200)
        wait_for("Prometheus", lambda: urllib.request.urlopen(f"http://{prometheus}/-/ready").status == 200)
        wait_for("tif-server", lambda: "serving" in procs.log("tif-server"))

        # REST traffic for the REST panels.
        for path in ("/healthz", "/v1/detectors"):
            request = urllib.request.Request(f"http://127.0.0.1:{http_port}{path}",
                                             headers={"Authorization": f"Bearer {TOKEN}"})
            with urllib.request.urlopen(request, timeout=10) as answer:
                if answer.status != 200:
                    problems.append(f"REST {path} answered {answer.status}")
        # A call with a wrong token, so the rejected-credentials panel and the error ratio have
        # something to show.
        sys.path.insert(0, stubs)
        import grpc
        from tif_trust._proto.tif.v1 import trust_service_pb2 as pb
        from tif_trust._proto.tif.v1 import trust_service_pb2_grpc as pb_grpc
        with grpc.insecure_channel(f"127.0.0.1:{grpc_port}") as channel:
            try:
                pb_grpc.TrustServiceStub(channel).ListDetectors(
                    pb.ListDetectorsRequest(), metadata=[("authorization", "Bearer wrong-token-0000000")],
                    timeout=10)
                problems.append("a wrong token was accepted")
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.UNAUTHENTICATED:
                    problems.append(f"a wrong token gave {e.code()}, expected UNAUTHENTICATED")

        client = subprocess.run(
            [os.path.join(bin_dir, "tif-client"), f"--server=127.0.0.1:{grpc_port}",
             f"--token={TOKEN}", f"--pushgateway={pushgateway}",
             f"--metrics_address=127.0.0.1:{ports['client_metrics']}",
             f"--policy={os.path.join(source_dir, 'models', 'policy_3drones.tifp')}",
             f"--out={os.path.join(tmp, 'report')}", "--types=noise,offset", "--rates=0.2",
             "--configurations=comprehensive", "--recoveries=historical_average",
             "--episodes=2", "--baseline_episodes=6"],
            capture_output=True, text=True, timeout=300)
        if client.returncode != 0:
            raise RuntimeError("tif-client failed:\n" + client.stdout + client.stderr)

        # Wait until Prometheus has scraped the pushed results and two scrapes of the server
        # after the run.
        def scraped():
            pushed = query(prometheus, 'count(tif_eval_formation_error_meters{job="tif_eval"})')
            samples = query(prometheus, f'count_over_time(tif_fitted_detectors[{RATE_WINDOW}])')
            return (pushed["data"]["result"] and samples["data"]["result"]
                    and float(samples["data"]["result"][0]["value"][1]) >= 3)
        wait_for("Prometheus to scrape the results", scraped)
        time.sleep(2.5)  # two more server scrapes, so the last counter values are in every rate

        # The checker itself: a metric nobody exports must come back empty.
        if query(prometheus, "tif_no_such_metric_total")["data"]["result"]:
            problems.append("a metric nobody exports returned series: the checks below are void")
        checked = 0
        for path in sorted(glob.glob(os.path.join(source_dir, "dashboards", "*.json"))):
            model = json.load(open(path))
            for v in model["templating"]["list"]:
                if v["type"] != "query":
                    continue
                m = re.fullmatch(r"label_values\((.*), *(\w+)\)", v["query"]["query"])
                values = get_json(f"http://{prometheus}/api/v1/label/{m.group(2)}/values?"
                                  + urllib.parse.urlencode({"match[]": m.group(1)}))
                if not values["data"]:
                    problems.append(f"{os.path.basename(path)} variable ${v['name']}: no values")
            for p in model["panels"]:
                for t in p["targets"]:
                    expr = substitute(t["expr"])
                    result = query(prometheus, expr)
                    checked += 1
                    where = f"{os.path.basename(path)} panel '{p['title']}'"
                    if result.get("status") != "success":
                        problems.append(f"{where}: query failed: {result}\n  {expr}")
                    elif not result["data"]["result"]:
                        problems.append(f"{where}: no series\n  {expr}")
        print(f"ran {checked} panel queries against Prometheus on {prometheus}")
    finally:
        procs.stop_all()
    for problem in problems:
        print("FAIL: " + problem, file=sys.stderr)
    if not problems:
        subprocess.run(["rm", "-rf", tmp])
        print("every dashboard query returned data")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
