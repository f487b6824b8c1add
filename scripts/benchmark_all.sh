#!/usr/bin/env bash
# The README's results: headroom (shipped copies refreshed) and the benchmark of every task on test and test-ood.
# Usage: scripts/benchmark_all.sh OUT_DIR [TASK ...]   (default: the four cases, v0 and v1)
# Time on a 2-core machine: about 5-10 min of headroom search and 2-3 min of benchmark per task and set.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/benchmark_all.sh OUT_DIR [TASK ...]}
shift
tasks=("$@")
if [ ${#tasks[@]} -eq 0 ]; then
  tasks=(ieee37_3mt_v0 aens_v0 ieee37_2mt_v0 ieee37_mt_sofc_v0 ieee37_3mt_v1 aens_v1 ieee37_2mt_v1 ieee37_mt_sofc_v1)
fi
for task in "${tasks[@]}"; do
  policies=no-pss,fixed-pss,all-trip,ieee1547-trip,time-only,random
  case "$task" in ieee37_mt_sofc*) ;; *) policies=$policies,mas ;; esac   # the MAS needs a controller database
  for set in test test-ood; do
    .venv/bin/python -m dgenv headroom "$task" --scenarios "$set" --out "$out/headroom/$task/$set" --ship --quiet
    .venv/bin/python -m dgenv benchmark "$task" --scenarios "$set" --out "$out/benchmark/$task/$set" --quiet \
      --policies "$policies"
  done
done
.venv/bin/python scripts/results_tables.py "$out"/headroom/*/* "$out"/benchmark/*/* > "$out/results_tables.md"
echo "wrote $out/results_tables.md"
