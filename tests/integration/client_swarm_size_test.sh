#!/usr/bin/env bash
# tif-client flies the swarm its policy file was trained for, in its dimension: a (briefly
# trained) policy of <agents> drones in <dims>D runs a one-scenario grid through the embedded
# service (fit, closed-loop calibration, filter, recovery), and the results it writes record
# that swarm. No metrics port (--metrics_address=): ctest runs the 2D and 3D cases at once.
# Usage: client_swarm_size_test.sh <bin dir> <agents> <dims> [extra tif-sim train flags]
set -euo pipefail
bin="$1"
agents="$2"
dims="$3"
shift 3
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$bin/tif-sim" train --agents "$agents" --dims "$dims" --steps 4000 --seed 3 "$@" \
  --out "$work/policy.tifp" >/dev/null
"$bin/tif-client" --policy "$work/policy.tifp" --types offset --rates 0.2 \
  --process independent --detectors dynamics --configurations comprehensive --recoveries model \
  --episodes 1 --baseline_episodes 6 --calibration_episodes 2 --metrics_address= \
  --out "$work/report" \
  > "$work/out.txt" 2>&1 || { cat "$work/out.txt"; exit 1; }
# The swarm the run recorded in its results (scenarios.json, what merges and comparisons read),
# not what it printed.
/usr/bin/python3 - "$work/report/scenarios.json" "$agents" "$dims" <<'PY'
import json, sys
path, agents, dims = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
with open(path) as f:
    results = json.load(f)
swarm = results["swarm"]
if (swarm["drones"], swarm["spatial_dims"]) != (agents, dims):
    sys.exit(f"{path} records {swarm['drones']} drones in {swarm['spatial_dims']}D, "
             f"expected the policy's {agents} in {dims}D")
scenarios = results["scenarios"]
if not scenarios:
    sys.exit(f"{path} records no scenario")
print(f"{agents} drones in {dims}D, {len(scenarios)} scenario(s) recorded")
PY
