#!/usr/bin/env bash
# tif-client flies the swarm its policy file was trained for: a (briefly trained) 4-drone policy
# runs a one-scenario grid through the embedded service, and the run says 4 drones and writes
# its report. Usage: client_swarm_size_test.sh <bin dir>
set -euo pipefail
bin="$1"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$bin/tif-sim" train --agents 4 --steps 4000 --seed 3 --out "$work/policy_4drones.tifp" >/dev/null
"$bin/tif-client" --policy "$work/policy_4drones.tifp" --types offset --rates 0.2 \
  --process independent --detectors dynamics --configurations comprehensive --recoveries model \
  --episodes 1 --baseline_episodes 6 --calibration_episodes 2 --out "$work/report" \
  > "$work/out.txt" 2>&1 || { cat "$work/out.txt"; exit 1; }
grep -q "tif-client: 4 drones (the policy's swarm)" "$work/out.txt" \
  || { echo "tif-client did not fly the policy's 4 drones:"; cat "$work/out.txt"; exit 1; }
rows=$(($(wc -l < "$work/report/scenarios.csv") - 1))
[ "$rows" -gt 0 ] || { echo "no scenario rows in the report"; exit 1; }
echo "4 drones, $rows scenario rows"
