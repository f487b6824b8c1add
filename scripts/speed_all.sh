#!/usr/bin/env bash
# The README's speed section: every mode of `dgenv bench`, one after the other, each as JSON in OUT_DIR
# (simulator.json, env.json, gpso.json, train.json, cold_start.json), with the load average before and after
# each mode in OUT_DIR/load.txt. Run it on a machine doing nothing else. About 10-15 min on 2 cores.
# Usage: scripts/speed_all.sh OUT_DIR
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/speed_all.sh OUT_DIR}
mkdir -p "$out"
: > "$out/load.txt"
for mode in simulator env gpso train cold_start; do
  case "$mode" in
    simulator) flag=() ;;
    cold_start) flag=(--cold-start) ;;
    *) flag=("--$mode") ;;
  esac
  echo "$mode start $(date -u +%H:%M:%S) load $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/load.txt"
  .venv/bin/python -m dgenv bench "${flag[@]}" --json > "$out/$mode.json.tmp"
  mv "$out/$mode.json.tmp" "$out/$mode.json"
  echo "$mode end $(date -u +%H:%M:%S) load $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/load.txt"
done
echo "wrote $out/{simulator,env,gpso,train,cold_start}.json and $out/load.txt"
