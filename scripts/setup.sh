#!/usr/bin/env bash
# Create .venv (if needed) and install dgenv into it. Usage: scripts/setup.sh [extra]
#   extra: "" (runtime) or "test" (adds pytest and ANDES for the validation tests)
# Torch: a CPU-capable build is enough; DGENV_TORCH (default torch==2.13.0) picks it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
say() { echo "setup: $*" >&2; }
if [ ! -x .venv/bin/python ]; then
  say "creating .venv with $("$PY" --version 2>&1)"
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
if ! .venv/bin/python -c "import torch" >/dev/null 2>&1; then
  say "installing ${DGENV_TORCH:-torch==2.13.0} (the largest download: a few minutes)"
  .venv/bin/python -m pip install --quiet "${DGENV_TORCH:-torch==2.13.0}"
fi
extra=${1:-}
say "installing dgenv${extra:+ [$extra]} and its dependencies (numba, gymnasium, stable-baselines3, ...)"
if [ -n "$extra" ]; then
  .venv/bin/python -m pip install --quiet -e ".[${extra}]"
else
  .venv/bin/python -m pip install --quiet -e .
fi
say "done: .venv is ready"
