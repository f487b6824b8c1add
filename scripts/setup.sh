#!/usr/bin/env bash
# Create a virtual environment (if needed) and install dgenv into it. Usage: scripts/setup.sh [extra]
#   extra: "" (runtime, .venv), "test" (.venv with pytest, ANDES and the learned baselines' extra
#   "marl") or "rllib" (a separate .venv-rllib with Ray RLlib, which pins gymnasium 1.2.2: the
#   RLlib trainer runs there, everything else in .venv on the current gymnasium)
# Torch: a CPU-capable build is enough; DGENV_TORCH (default torch==2.13.0) picks it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
extra=${1:-}
VENV=.venv
[ "$extra" = "rllib" ] && VENV=.venv-rllib
say() { echo "setup: $*" >&2; }
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV with $("$PY" --version 2>&1)"
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
if ! "$VENV/bin/python" -c "import torch" >/dev/null 2>&1; then
  say "installing ${DGENV_TORCH:-torch==2.13.0} into $VENV (the largest download: a few minutes)"
  "$VENV/bin/python" -m pip install --quiet "${DGENV_TORCH:-torch==2.13.0}"
fi
say "installing dgenv${extra:+ [$extra]} and its dependencies into $VENV (numba, gymnasium, stable-baselines3, ...)"
if [ -n "$extra" ]; then
  "$VENV/bin/python" -m pip install --quiet -e ".[${extra}]"
else
  "$VENV/bin/python" -m pip install --quiet -e .
fi
if [ "$extra" != "rllib" ]; then
  "$VENV/bin/python" -m dgenv warmup      # compile the kernels once (a few seconds when already cached)
fi
say "done: $VENV is ready"
