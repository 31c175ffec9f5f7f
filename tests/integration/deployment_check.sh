#!/usr/bin/env bash
# What can be checked of the deployment without a Docker engine: the compose file validates, the
# Prometheus config passes promtool, the Dockerfile's build commands are the project's scripts,
# every binary and file the images and compose reference exists, and the Kubernetes manifests
# name the ports, probes, header and flags the binaries have (k8s_check.py).
set -euo pipefail
root="$1"
bin="$2"
cd "$root"
docker-compose -f docker/compose.yaml config -q
promtool check config docker/prometheus/prometheus.yml >/dev/null
grep -q 'scripts/setup && scripts/build' docker/Dockerfile
for b in $(grep -o 'build/bin/[a-z-]*' docker/Dockerfile | sort -u); do
  test -x "$bin/$(basename "$b")" || { echo "Dockerfile copies $b, which the build does not make"; exit 1; }
done
grep -q 'tif-health' docker/Dockerfile
# Every file compose mounts exists (the dashboards and their provisioning, Prometheus's config).
for f in $(grep -oE '\.\./dashboards[^:]*|\./prometheus/[^:]*' docker/compose.yaml); do
  test -e "docker/$f" || { echo "compose.yaml mounts docker/$f, which does not exist"; exit 1; }
done
grep -q 'client/configs' docker/Dockerfile
/usr/bin/python3 tests/integration/k8s_check.py "$root" "$bin"
echo "7 passed, 0 failed"
