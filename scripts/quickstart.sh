#!/usr/bin/env bash
# Set up and run the main job: the dissertation's Table 4.9 (the reference multi-agent system on
# faults A-N of Table 4.8, IEEE 37-node feeder with three microturbines), written to
# out/table-4.9 as CSV, markdown report and PNG figures; plus one fault simulation as CSV/PNG (a
# 100 ms fault near bus 4 with the line kept: ridden through, so the command exits 0).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p out
.venv/bin/dgenv reproduce table-4.9 --out out/table-4.9
.venv/bin/dgenv simulate ieee37_3mt --fault line=4-5 --t-fault 1.0 --t-clear 1.1 --clear-mode keep \
  --t-end 5 --out out/ieee37_3mt_fault.csv --plot out/ieee37_3mt_fault.png
