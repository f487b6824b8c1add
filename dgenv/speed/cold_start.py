"""``dgenv bench --cold-start --json``: how long a new user waits for the first result.

Each figure comes from a child process (``python -c ...``) whose numba cache directory
(``NUMBA_CACHE_DIR``) starts empty, so it compiles every kernel it uses, as a first run on a
fresh machine does; then the same commands in a second child process with the cache the first
one wrote (warm: what every later run pays). Measured per child:

- ``env``: seconds from the start of the process to the end of ``import dgenv.envs``, of
  ``make_parallel(task)``, of the first ``reset(seed=0)`` and of the first ``step`` (every
  agent keeping its setting): ``import_s``, ``make_s``, ``first_reset_s``, ``first_step_s``,
  cumulative, so ``first_step_s`` is the whole wait;
- ``simulate``: the wall time of ``dgenv simulate CASE`` with :data:`SIMULATE` (a 5 s fault
  run of the CLI: the CSV written, the verdict printed), ``wall_s``.

- ``warmup``: the wall time of ``dgenv warmup`` (``scripts/setup.sh`` runs it after installing)
  from an empty cache, its two parts, and then the ``env`` record (``then_env``).

The Python interpreter's own start and the imports count, as a user sees them. Goals: first
step and a 5 s ``simulate`` under 10 s cold; warm no slower than before.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

TASK = "ieee37_3mt_v0"
SIM_CASE = "ieee37_3mt"
SIMULATE = ("--fault", "line=4-5", "--t-fault", "1.0", "--t-clear", "1.1", "--clear-mode", "keep", "--t-end", "5")
"""The ``dgenv simulate`` arguments of the measurement: a 100 ms bolted fault at the bus-4 end of
line 4-5, removed with the line kept (a stable run), 5 s simulated."""

_ENV_CHILD = """
import json, time
t0 = time.perf_counter()
import dgenv.envs as E
t1 = time.perf_counter()
env = E.make_parallel({task!r})
t2 = time.perf_counter()
env.reset(seed=0)
t3 = time.perf_counter()
env.step({{a: 0 for a in env.agents}})
t4 = time.perf_counter()
print(json.dumps({{"import_s": t1 - t0, "make_s": t2 - t0, "first_reset_s": t3 - t0, "first_step_s": t4 - t0}}))
"""


def _child(args: list, cache: str, what: str, ok=(0,)):
    """Run ``python args`` with numba cache ``cache``; ``(completed process, wall s)``.
    ``RuntimeError`` naming ``what`` and the child's last line when its exit code is not in ``ok``."""
    start = time.perf_counter()
    p = subprocess.run([sys.executable, *args], capture_output=True, text=True,
                       env={**os.environ, "NUMBA_CACHE_DIR": cache})
    if p.returncode not in ok:
        raise RuntimeError(f"bench --cold-start: {what} failed: {p.stderr.strip().splitlines()[-1:]}")
    return p, time.perf_counter() - start


def _child_env(task: str, cache: str) -> dict:
    """The ``env`` record of one child process with numba cache ``cache`` (module docstring)."""
    p, wall = _child(["-c", _ENV_CHILD.format(task=task)], cache, "the environment child")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["process_s"] = wall
    return {k: round(v, 2) for k, v in out.items()}


def _child_simulate(case: str, cache: str) -> dict:
    """The ``simulate`` record: wall time of :data:`SIMULATE` on ``case`` with cache ``cache``."""
    with tempfile.TemporaryDirectory(prefix="dgenv-cold-out-") as tmp:
        p, wall = _child(["-m", "dgenv", "simulate", case, *SIMULATE, "--out", os.path.join(tmp, "run.csv")],
                         cache, "dgenv simulate", ok=(0, 3))     # 3: the run ended unstable, still a result
    return {"wall_s": round(wall, 2), "exit": p.returncode}


def cold_start_bench(task: str = TASK, case: str = SIM_CASE, progress: bool = True) -> dict:
    """Measure and return the cold and warm start (module docstring) as a JSON-ready dict."""
    from ..envs import info_for
    from .common import Stages, machine

    info_for(task)                                  # a clear error for an unknown task, before minutes of work
    stages = Stages(["env, cold", "env, warm", "simulate, cold", "simulate, warm", "warmup"], "bench --cold-start",
                    on=progress)
    out = {"what": "seconds to a first result, each in a child process; cold: empty numba cache",
           "task": task, "case": case, "machine": machine(),
           "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "load_avg": [round(os.getloadavg()[0], 2)]}
    with tempfile.TemporaryDirectory(prefix="dgenv-cold-env-") as cache:
        stages.next("env, cold")
        cold = _child_env(task, cache)
        stages.next("env, warm")
        out["env"] = {"cold": cold, "warm": _child_env(task, cache)}
    with tempfile.TemporaryDirectory(prefix="dgenv-cold-sim-") as cache:
        stages.next("simulate, cold")
        cold = _child_simulate(case, cache)
        stages.next("simulate, warm")
        out["simulate"] = {"cold": cold, "warm": _child_simulate(case, cache)}
    with tempfile.TemporaryDirectory(prefix="dgenv-cold-warmup-") as cache:
        stages.next("warmup")
        p, wall = _child(["-m", "dgenv", "warmup", "--json"], cache, "dgenv warmup")
        out["warmup"] = {"wall_s": round(wall, 2),
                         "parts": json.loads(p.stdout.strip().splitlines()[-1])["parts"],
                         "then_env": _child_env(task, cache)}
    stages.close()
    out["load_avg"].append(round(os.getloadavg()[0], 2))
    return out
