#!/usr/bin/env bash
# tif-client flies the swarm its policy file was trained for, in its dimension: a (briefly
# trained) policy of <agents> drones in <dims>D runs a one-scenario grid through the embedded
# service (fit, closed-loop calibration, filter, recovery), and the run says so and writes its
# report. No metrics port (--metrics_address=): ctest runs the 2D and 3D cases at once.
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
grep -q "tif-client: $agents drones in ${dims}D (the policy's swarm)" "$work/out.txt" \
  || { echo "tif-client did not fly the policy's $agents drones in ${dims}D:"; cat "$work/out.txt"; exit 1; }
rows=$(($(wc -l < "$work/report/scenarios.csv") - 1))
[ "$rows" -gt 0 ] || { echo "no scenario rows in the report"; exit 1; }
echo "$agents drones in ${dims}D, $rows scenario rows"
