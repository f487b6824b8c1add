"""``dgenv warmup``: compile every kernel into numba's cache once, on both cores.

A first run of a new version on a machine compiles the simulator's kernels and the environments'
bookkeeping (``dgenv bench --cold-start`` measures the wait). ``dgenv warmup`` pays that once, up
front: two child processes compile at the same time, each by running the code that needs the
kernels on small problems (:data:`PARTS`): for each model set of the shipped cases, the system's
initialisation, the serial kernel, the linearisation and, for the cases with environments, the
thread-pool kernel (``Simulator(parallel=True)``, the default outside the environments); in the
first process also the environments' bookkeeping (v0 and v1, parallel and vector views). Both
write to the cache every later process reads (``dgenv.sim.jit``), so a run after it starts warm.
``scripts/setup.sh`` runs it after installing; with a warm cache it takes a few seconds. A first
run without it starts it in the background (``dgenv.sim.tiers``), which reads the markers it
writes: one per part as soon as that part is compiled, and one at the end.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

PARTS = {
    "environments": (("ieee37_3mt", True), ("ieee37_mt_sofc", True)),
    "other cases": (("aens", True), ("wscc9", False), ("wscc9_gencls", False)),
}
"""The two processes' cases, ``(case, with its thread-pool kernel)``: every model set of the shipped
cases once (``dgenv.sim.kernels``; the other feeders share ``ieee37_3mt``'s), split so that both
take about as long; the first also compiles the environments' bookkeeping. The thread-pool kernel
(about 9 s per set) is compiled for the cases with environments, whose vector environments and
batched runs use it; a single scenario always runs in the calling thread."""


def compile_case(name: str):
    """The serial kernels of case ``name``'s model set: the system initialised, a few steps of the
    serial kernel with a fault and a trip, the derivatives at the initial point, the linearisation
    (``dgenv.smallsignal``). Returns the simulator; its kernel is marked compiled
    (``dgenv.sim.tiers.PART_MARKER``)."""
    from .cases import load_case
    from .sim import dispatch, tiers
    from .sim.engine import Simulator
    from .sim.events import Fault, GenSwitch
    from .smallsignal import linearise

    sim = Simulator(load_case(name), batch=2, record="all", parallel=False)
    net = sim.system.net
    sim.add_events([Fault(net.bus_ids[1], 0.01, 0.03)], scenarios=[0])
    sim.add_events([GenSwitch(sim.system.gen_ids[-1], 0.02)], scenarios=[1])
    linearise(sim, check_equilibrium=False)
    sim.advance(0.04)
    sim.derivatives(0)
    tiers.write_marker(dispatch.generated_key(sim._kernel))
    return sim


def compile_thread_pool(sim) -> None:
    """The thread-pool kernel of ``sim``'s model set (``Simulator(parallel=True)``: two scenarios on
    numba's threads, the same compiled scenario body)."""
    from .sim.engine import Simulator

    Simulator(sim.system, batch=2, record="gens", parallel=True).advance(0.02)


ENVIRONMENTS_CASE = "ieee37_3mt"
"""The case whose environments :func:`compile_environments` steps by default."""


def compile_environments(case: str = ENVIRONMENTS_CASE) -> None:
    """The environments' bookkeeping: a v0 and a v1 parallel env and vector env of ``case``
    stepped for a few intervals with seeded random actions (a new episode where every agent has
    disconnected)."""
    from .envs import make_parallel
    from .envs.defaults import ENVS, ENVS_V1
    from .envs.v1 import DGVectorEnvV1
    from .envs.vector import DGVectorEnv

    for name in (ENVS[case].name, ENVS_V1[case].name):
        env = make_parallel(name)
        for i, agent in enumerate(env.possible_agents):
            env.action_space(agent).seed(i)
        env.reset(seed=0)
        for _ in range(3):
            if not env.agents:              # every agent disconnected: the episode is over
                env.reset(seed=1)
            env.step({a: env.action_space(a).sample() for a in env.agents})
    for cls in (DGVectorEnv, DGVectorEnvV1):
        vec = cls(case, num_envs=2, num_threads=1)
        vec.action_space.seed(0)
        vec.reset(seed=0)
        for _ in range(3):
            vec.step(vec.action_space.sample())


def kernel_part(name: str) -> str:
    """The marker name (``dgenv.sim.tiers.PART_MARKER``) of shipped case ``name``'s model-set
    kernel (the kernel module is made, not compiled)."""
    from .cases import load_case
    from .sim import dispatch, kernels
    from .sim.system import DynamicSystem

    return dispatch.generated_key(kernels.for_system(DynamicSystem(load_case(name))))


def first_used(cases, used, part_of=kernel_part) -> tuple:
    """``cases`` (``(name, thread_pool)`` pairs) with those whose kernel a waiting first run has
    used (``used``: its part names, ``dgenv.sim.tiers.FIRST_VARIABLE``) first, each group in its
    own order."""
    if not used:
        return tuple(cases)
    mine = [c for c in cases if part_of(c[0]) in used]
    return tuple(mine + [c for c in cases if c not in mine])


def run_part(part: str) -> None:
    """Compile one part (:data:`PARTS`) in this process, in the order that lets a first run
    waiting for it switch soonest (``dgenv.sim.tiers``): each case's serial kernels, marked as
    each is done, those of the kernels the waiting run uses first (:func:`first_used`), the
    environments' bookkeeping right after the first case with that case's environments (marked
    ``environments``; those of :data:`ENVIRONMENTS_CASE` after the other cases when the first was
    another), then the thread-pool kernels."""
    from .sim import tiers

    used = set(filter(None, os.environ.get(tiers.FIRST_VARIABLE, "").split(",")))
    sims = []
    first = ENVIRONMENTS_CASE
    for i, (name, thread_pool) in enumerate(first_used(PARTS[part], used)):
        sims.append((compile_case(name), thread_pool))
        if part == "environments" and i == 0:
            from .envs.core_kernels import COMPILE_PART

            first = name
            compile_environments(name)
            tiers.write_marker(COMPILE_PART)
    if first != ENVIRONMENTS_CASE:
        compile_environments()
    for sim, thread_pool in sims:
        if thread_pool:
            compile_thread_pool(sim)


def _hold_lock(progress: bool) -> int:
    """The compile lock (``dgenv.sim.tiers.LOCK``): the descriptor passed by the process that
    started this one in the background, or taken here, waiting for a compile already running."""
    from .sim import tiers

    if tiers.fcntl is None:             # pragma: no cover - no file locks (Windows)
        return -1
    if "DGENV_WARMUP_LOCK_FD" in os.environ:
        return int(os.environ.pop("DGENV_WARMUP_LOCK_FD"))
    fd = tiers.try_lock()
    if fd is None:
        if progress:
            print(f"dgenv warmup: waiting for the compile already running (log: {tiers.cache_path(tiers.LOG)})",
                  file=sys.stderr)
        fd = tiers.open_lock()
        tiers.fcntl.flock(fd, tiers.fcntl.LOCK_EX)
    return fd


def warmup(progress: bool = True) -> dict:
    """Compile both parts (:data:`PARTS`) in two child processes at once, holding the compile
    lock, then mark the cache compiled (``dgenv.sim.tiers.MARKER``: processes started after it
    run compiled from their first call); ``{"wall_s", "parts": {part: s}, "cache"}``.
    ``RuntimeError`` with the child's last line when one fails (and no marker)."""
    from .sim import tiers
    from .sim.jit import nb

    lock = _hold_lock(progress)
    try:
        return _compile_parts(progress, nb.config.CACHE_DIR, tiers)
    finally:
        if lock >= 0:
            os.close(lock)


def _compile_parts(progress: bool, cache: str, tiers) -> dict:
    if progress:
        print(f"dgenv warmup: compiling the kernels into {cache} (two processes; "
              f"about a minute from an empty cache, a few seconds when warm)", file=sys.stderr)
    t0 = time.perf_counter()
    env = {**os.environ, "DGENV_JIT": "inline"}
    procs = {part: (subprocess.Popen([sys.executable, "-c", f"import dgenv.warmup as w; w.run_part({part!r})"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env),
                    time.perf_counter()) for part in PARTS}
    out = {}
    while len(out) < len(procs):
        for part, (p, start) in procs.items():
            if part not in out and p.poll() is not None:
                out[part] = round(time.perf_counter() - start, 2)
        time.sleep(0.05)
    for part, (p, _) in procs.items():
        err = p.stderr.read()
        if p.returncode != 0:
            last = (err or "").strip().splitlines()[-1:] or ["(no message)"]
            raise RuntimeError(f"warmup: compiling the {part} failed: {last[0]}")
    tiers.write_marker()
    res = {"wall_s": round(time.perf_counter() - t0, 2), "parts": out, "cache": cache}
    if progress:
        print(f"dgenv warmup: done in {res['wall_s']:.1f} s", file=sys.stderr)
    return res


def add_cli(sub) -> None:
    """The ``dgenv warmup`` command."""
    p = sub.add_parser("warmup", help="compile every kernel into numba's cache once (two processes)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--json", action="store_true", help="print the timings as one JSON object")
    p.add_argument("--background", action="store_true",
                   help="as started by a first run (dgenv.sim.tiers): the output goes to the cache's warmup.log")
    p.set_defaults(func=_cmd)


def _cmd(args) -> int:
    import json

    res = warmup(progress=not args.json)
    if args.background:
        print(f"dgenv warmup (background): done in {res['wall_s']:.1f} s", file=sys.stderr)
    if args.json:
        print(json.dumps(res))
    return 0
