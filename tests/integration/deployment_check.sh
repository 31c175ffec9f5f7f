#!/usr/bin/env bash
# What can be checked of the deployment without a Docker engine: the compose file validates, the
# Prometheus config passes promtool, the Dockerfile's build commands are the project's scripts,
# and every binary the images reference is built by CMake.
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
echo "4 passed, 0 failed"
