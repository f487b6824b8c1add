"""Environment speed (``dgenv bench --env --json``): environment steps per second with random actions.

Two measurements per case, both with the default options (20 ms control interval, discrete
actions, the default scenario list) and uniformly random actions (the agents' own legal
actions for the parallel env; the vector env's ``action_space.sample()``, whose masked choices
are ignored as the environments document), episodes reset as they end:

- ``single``: one PettingZoo parallel env, steps per second (one step = all agents act);
- ``batched``: the vector env with ``num_envs = 64`` on one thread (``num_threads=1``),
  env-steps per second (``64`` per call), measured after as many warm-up steps as it measures:
  the warm-up fills the simulators' caches of reduced networks (one per network condition met:
  fault, line and breaker states), as a training run of millions of steps has them;
  ``warmup_env_steps_per_s_cpu`` is the rate over the warm-up itself (the cold start, which
  builds those networks);
- ``batched_threads``: the same with every thread (``threads``, the vector env's default), and
  ``speedup_wall``, its wall-time rate over the one-thread one (v0 tasks).

Each figure is given against wall time and against the process's CPU time (``_cpu``): on a
machine shared with other work the CPU-time figure is the single-core cost. ``kernel_share``
is the fraction of the batched step spent in the compiled simulator call. Targets:
2,000 steps/s single and 30,000 env-steps/s batched, on one core.

The v1 tasks (``dgenv.envs.v1``) are measured the same way in the same run, under ``"v1"``:
random legal component actions for the parallel env (each of ``[pss, fuel, vref, breaker]``
drawn among its legal choices), ``action_space.sample()`` for the vector env, with the v1
defaults (reconnection on, agents stay after tripping, the ship's isolate action);
``["v1"]["batched_ratio"]`` is v1's batched CPU rate over v0's, per case. Random actions end
v1 episodes more often than v0's (the breaker component alone disconnects or isolates a DG in
half the draws on the ship, against one in seven for v0's ``Discrete(7)``), so the batched
figures also measure episode turnover; ``["v1"]["batched_keep"]`` measures both versions with
every agent keeping everything (the same episodes, no trips) and ``batched_keep_ratio`` compares
the per-step cost of the two interfaces alone.

The cases measured (:data:`CASES`) are those whose profile has ``speed_bench``
(:data:`dgenv.cases.profiles.PROFILES`).
"""

from __future__ import annotations

import time

import numpy as np

from ..cases.profiles import cases_where

TARGET_SINGLE, TARGET_BATCHED = 2000.0, 30000.0
#: the cases measured: those whose profile has ``speed_bench`` (:data:`dgenv.cases.profiles.PROFILES`)
CASES = cases_where("speed_bench")


def _legal(mask, u) -> int:
    legal = np.flatnonzero(mask)
    return int(legal[int(u * legal.size)])


def _single(case: str, steps: int, seed: int, version: int = 0) -> dict:
    from ..envs import make_parallel
    from ..envs.defaults import ENVS, ENVS_V1

    env = make_parallel((ENVS_V1 if version else ENVS)[case].name)
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)

    def run(n):
        nonlocal infos
        episodes = 0
        u = rng.random((n, len(env.possible_agents), 4))
        for k in range(n):
            if not env.agents:
                _, infos = env.reset()
                episodes += 1
            acts = {}
            for i, a in enumerate(env.agents):
                m = infos[a]["action_mask"]
                acts[a] = np.array([_legal(c, u[k, i, j]) for j, c in enumerate(m)]) if version \
                    else _legal(m, u[k, i, 0])
            _, _, _, _, infos = env.step(acts)
        return episodes

    run(max(20, steps // 10))
    w0, c0 = time.perf_counter(), time.process_time()
    episodes = run(steps)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {"steps": steps, "episodes_ended": episodes, "steps_per_s": steps / wall, "steps_per_s_cpu": steps / cpu,
            "dt_s": env.core.entry[0].sim.dt}


def _batched(case: str, num_envs: int, steps: int, seed: int, version: int = 0, keep: bool = False,
             threads: int = 1) -> dict:
    from ..envs.v1 import DGVectorEnvV1
    from ..envs.vector import DGVectorEnv

    vec = (DGVectorEnvV1 if version else DGVectorEnv)(case, num_envs=num_envs, num_threads=threads)
    vec.reset(seed=seed)
    vec.action_space.seed(seed)
    acts = [np.zeros(vec.action_space.shape, dtype=vec.action_space.dtype)] if keep else \
        [vec.action_space.sample() for _ in range(64)]
    warm = max(5, steps)
    c0 = time.process_time()
    for k in range(warm):
        vec.step(acts[k % len(acts)])
    cold = warm * num_envs / (time.process_time() - c0)
    kernel = [0.0]
    sims = list(vec.core.pools.values())
    inner = sims[0].sim._run             # the kernel in use (serial or the thread pool's)

    def timed(*args):
        t = time.perf_counter()
        inner(*args)
        kernel[0] += time.perf_counter() - t

    ended = 0
    for e in sims:
        e.sim._run = timed
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        for k in range(steps):
            _, _, te, tr, _ = vec.step(acts[k % len(acts)])
            ended += int((te | tr).sum())
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        for e in sims:
            e.sim._run = inner
    n = steps * num_envs
    return {"num_envs": num_envs, "steps": steps, "episodes_ended": ended, "env_steps_per_s": n / wall,
            "env_steps_per_s_cpu": n / cpu, "kernel_share": kernel[0] / wall, "warmup_steps": warm,
            "warmup_env_steps_per_s_cpu": cold}


def env_bench(json: bool = True, quick: bool = False, cases=CASES, num_envs: int = 64, seed: int = 0,
              v1: bool = True, progress: bool = True) -> dict:
    """Measure and return the environment benchmark (module docstring) as a JSON-ready dict.

    ``quick``: fewer steps (a smoke test); ``v1``: measure the v1 tasks too, each case right
    after its v0 task; ``progress``: a bar of the cases on stderr. ``json`` is accepted for the
    CLI's symmetry; the result is always a plain dict of numbers and strings.
    """
    import numba

    from .common import Stages, machine

    threads = numba.config.NUMBA_NUM_THREADS
    single_steps, batched_steps = (300, 20) if quick else (3000, 150)
    out = {"what": "steps per second with random actions, 20 ms control interval, default scenarios",
           "machine": machine(), "simulator": "serial kernel (num_threads=1, the environments' default)",
           "targets": {"single_steps_per_s": TARGET_SINGLE, "batched_env_steps_per_s": TARGET_BATCHED},
           "single": {}, "batched": {}, "batched_threads": {}, "threads": threads}
    new, keep = {"single": {}, "batched": {}}, {}
    stages = Stages(cases, "dgenv bench --env", progress)
    for case in cases:
        stages.next(case)
        out["single"][case] = _single(case, single_steps, seed)
        out["batched"][case] = _batched(case, num_envs, batched_steps, seed)
        out["batched_threads"][case] = _batched(case, num_envs, batched_steps, seed, threads=threads)
        out["batched_threads"][case]["speedup_wall"] = (out["batched_threads"][case]["env_steps_per_s"]
                                                        / out["batched"][case]["env_steps_per_s"])
        if v1:
            new["single"][case] = _single(case, single_steps, seed, version=1)
            new["batched"][case] = _batched(case, num_envs, batched_steps, seed, version=1)
            keep[case] = {"v0": _batched(case, num_envs, batched_steps, seed, keep=True),
                          "v1": _batched(case, num_envs, batched_steps, seed, version=1, keep=True)}
    stages.close()
    out["meets_targets"] = _targets(out, cases)
    if v1:
        new["meets_targets"] = _targets(new, cases)
        new["batched_ratio"] = {case: new["batched"][case]["env_steps_per_s_cpu"]
                                / out["batched"][case]["env_steps_per_s_cpu"] for case in cases}
        new["batched_keep"] = keep
        new["batched_keep_ratio"] = {case: keep[case]["v1"]["env_steps_per_s_cpu"]
                                     / keep[case]["v0"]["env_steps_per_s_cpu"] for case in cases}
        out["v1"] = new
    return out


def _targets(res: dict, cases) -> dict:
    return {case: {"single": res["single"][case]["steps_per_s_cpu"] >= TARGET_SINGLE,
                   "batched": res["batched"][case]["env_steps_per_s_cpu"] >= TARGET_BATCHED} for case in cases}
