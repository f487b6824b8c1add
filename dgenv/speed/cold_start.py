"""``dgenv bench --cold-start --json``: how long a new user waits for the first result.

Each figure comes from a child process (``python -c ...``) whose numba cache directory
(``NUMBA_CACHE_DIR``) starts empty, as a first run on a fresh machine does. In the default
mode (``DGENV_JIT=auto``, ``dgenv.sim.tiers``) such a process runs its kernels uncompiled and
starts the compile in the background; the benchmark then waits for that compile to finish
(``background_compile_s``, counted from the start of the cold child) and runs the same command
in a second child with the cache it wrote (warm: what every later run pays). A third child, with
an empty cache of its own and ``DGENV_JIT=inline``, compiles what it uses in the process before
its first result (``cold_compiling_here``: the wait without the uncompiled tier). Measured per
child:

- ``env``: seconds from the start of the process to the end of ``import dgenv.envs``, of
  ``make_parallel(task)``, of the first ``reset(seed=0)`` and of the first ``step`` (every
  agent keeping its setting): ``import_s``, ``make_s``, ``first_reset_s``, ``first_step_s``,
  cumulative, so ``first_step_s`` is the whole wait;
- ``simulate``: the wall time of ``dgenv simulate CASE`` with :data:`SIMULATE` (a 5 s fault
  run of the CLI: the CSV written, the verdict printed), ``wall_s``.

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


BACKGROUND_TIMEOUT_S = 900.0
"""How long the benchmark waits for a background compile before it stops it and fails."""


def _child(args: list, cache: str, what: str, ok=(0,), mode: str = "auto"):
    """Run ``python args`` with numba cache ``cache`` and ``DGENV_JIT=mode``; ``(completed
    process, wall s)``. ``RuntimeError`` naming ``what`` and the child's last line when its exit
    code is not in ``ok``."""
    start = time.perf_counter()
    p = subprocess.run([sys.executable, *args], capture_output=True, text=True,
                       env={**os.environ, "NUMBA_CACHE_DIR": cache, "DGENV_JIT": mode})
    if p.returncode not in ok:
        raise RuntimeError(f"bench --cold-start: {what} failed: {p.stderr.strip().splitlines()[-1:]}")
    return p, time.perf_counter() - start


def _child_env(task: str, cache: str, mode: str = "auto") -> dict:
    """The ``env`` record of one child process with numba cache ``cache`` (module docstring)."""
    p, wall = _child(["-c", _ENV_CHILD.format(task=task)], cache, "the environment child", mode=mode)
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["process_s"] = wall
    return {k: round(v, 2) for k, v in out.items()}


def _child_simulate(case: str, cache: str, mode: str = "auto") -> dict:
    """The ``simulate`` record: wall time of :data:`SIMULATE` on ``case`` with cache ``cache``."""
    with tempfile.TemporaryDirectory(prefix="dgenv-cold-out-") as tmp:
        p, wall = _child(["-m", "dgenv", "simulate", case, *SIMULATE, "--out", os.path.join(tmp, "run.csv")],
                         cache, "dgenv simulate", ok=(0, 3), mode=mode)   # 3: the run ended unstable, a result
    return {"wall_s": round(wall, 2), "exit": p.returncode}


def _wait_for_background(cache: str, since: float) -> float:
    """Seconds from ``since`` (``time.perf_counter()``) until the background compile for
    ``cache`` marks it done; ``RuntimeError`` (and the compile stopped) when it ends without the
    marker or runs past :data:`BACKGROUND_TIMEOUT_S`."""
    import signal

    from ..sim import tiers

    marker, pid_file = os.path.join(cache, tiers.MARKER), os.path.join(cache, tiers.PID)
    deadline = time.perf_counter() + BACKGROUND_TIMEOUT_S
    while not os.path.isfile(marker):
        pid = int(open(pid_file).read()) if os.path.isfile(pid_file) else None
        if pid is None or not _alive(pid) or time.perf_counter() > deadline:
            if os.path.isfile(marker):              # finished between the two looks
                break
            if pid is not None:
                try:
                    os.killpg(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            log = os.path.join(cache, tiers.LOG)
            last = open(log).read().strip().splitlines()[-1:] if os.path.isfile(log) else []
            raise RuntimeError(f"bench --cold-start: the background compile in {cache} did not finish "
                               f"(its log ends: {last[0] if last else '(no log)'})")
        time.sleep(0.2)
    return time.perf_counter() - since


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _cold_then_warm(run, label: str, stages) -> dict:
    """``run(cache, mode)`` cold in the default mode, the wait for its background compile, then
    warm; and cold compiling in the process, with a cache of its own."""
    with tempfile.TemporaryDirectory(prefix="dgenv-cold-") as cache:
        stages.next(f"{label}, cold")
        start = time.perf_counter()
        rec = {"cold": run(cache, "auto")}
        stages.next(f"{label}, background compile")
        rec["background_compile_s"] = round(_wait_for_background(cache, start), 2)
        stages.next(f"{label}, warm")
        rec["warm"] = run(cache, "auto")
    with tempfile.TemporaryDirectory(prefix="dgenv-cold-inline-") as cache:
        stages.next(f"{label}, compiling here")
        rec["cold_compiling_here"] = run(cache, "inline")
    return rec


def cold_start_bench(task: str = TASK, case: str = SIM_CASE, progress: bool = True) -> dict:
    """Measure and return the cold and warm start (module docstring) as a JSON-ready dict."""
    from ..envs import info_for
    from .common import Stages, machine

    info_for(task)                                  # a clear error for an unknown task, before minutes of work
    names = [f"{w}, {s}" for w in ("env", "simulate") for s in ("cold", "background compile", "warm",
                                                                 "compiling here")]
    stages = Stages(names, "bench --cold-start", on=progress)
    out = {"what": "seconds to a first result, each in a child process; cold: empty numba cache",
           "task": task, "case": case, "machine": machine(),
           "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "load_avg": [round(os.getloadavg()[0], 2)]}
    out["env"] = _cold_then_warm(lambda cache, mode: _child_env(task, cache, mode), "env", stages)
    out["simulate"] = _cold_then_warm(lambda cache, mode: _child_simulate(case, cache, mode), "simulate", stages)
    stages.close()
    out["load_avg"].append(round(os.getloadavg()[0], 2))
    return out
