"""``dgenv bench --env --json``: environment steps per second with random actions.

Two measurements per case, both with the default options (20 ms control interval, discrete
actions, the default scenario list) and uniformly random actions (the agents' own legal
actions for the parallel env; the vector env's ``action_space.sample()``, whose masked choices
are ignored as the environments document), episodes reset as they end:

- ``single``: one PettingZoo parallel env, steps per second (one step = all agents act);
- ``batched``: the vector env with ``num_envs = 64``, env-steps per second (``64`` per call),
  measured after as many warm-up steps as it measures: the warm-up fills the simulators' caches
  of reduced networks (one per network condition met: fault, line and breaker states), as a
  training run of millions of steps has them; ``warmup_env_steps_per_s_cpu`` is the rate over
  the warm-up itself (the cold start, which builds those networks).

Each figure is given against wall time and against the process's CPU time (``_cpu``): on a
machine shared with other work the CPU-time figure is the single-core cost. ``kernel_share``
is the fraction of the batched step spent in the compiled simulator call. Targets:
2,000 steps/s single and 30,000 env-steps/s batched, on one core.
"""

from __future__ import annotations

import time

import numpy as np

TARGET_SINGLE, TARGET_BATCHED = 2000.0, 30000.0
CASES = ("ieee37_2mt", "ieee37_3mt", "ieee37_mt_sofc", "aens")


def _single(case: str, steps: int, seed: int) -> dict:
    from . import make_parallel

    env = make_parallel(case)
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)

    def run(n):
        nonlocal infos
        episodes = 0
        u = rng.random((n, len(env.possible_agents)))
        for k in range(n):
            if not env.agents:
                _, infos = env.reset()
                episodes += 1
            acts = {}
            for i, a in enumerate(env.agents):
                legal = np.flatnonzero(infos[a]["action_mask"])
                acts[a] = int(legal[int(u[k, i] * legal.size)])
            _, _, _, _, infos = env.step(acts)
        return episodes

    run(max(20, steps // 10))
    w0, c0 = time.perf_counter(), time.process_time()
    episodes = run(steps)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {"steps": steps, "episodes_ended": episodes, "steps_per_s": steps / wall, "steps_per_s_cpu": steps / cpu,
            "dt_s": env.core.entry[0].sim.dt}


def _batched(case: str, num_envs: int, steps: int, seed: int) -> dict:
    from ..sim import engine
    from .vector import DGVectorEnv

    vec = DGVectorEnv(case, num_envs=num_envs)
    vec.reset(seed=seed)
    vec.action_space.seed(seed)
    acts = [vec.action_space.sample() for _ in range(64)]
    warm = max(5, steps)
    c0 = time.process_time()
    for k in range(warm):
        vec.step(acts[k % len(acts)])
    cold = warm * num_envs / (time.process_time() - c0)
    kernel = [0.0]
    inner = engine.run_serial

    def timed(*args):
        t = time.perf_counter()
        inner(*args)
        kernel[0] += time.perf_counter() - t

    ended = 0
    sims = list(vec.core.sims.values())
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


def env_bench(json: bool = True, quick: bool = False, cases=CASES, num_envs: int = 64, seed: int = 0) -> dict:
    """Measure and return the environment benchmark (module docstring) as a JSON-ready dict.

    ``quick``: fewer steps (a smoke test). ``json`` is accepted for the CLI's symmetry; the
    result is always a plain dict of numbers and strings.
    """
    from ..bench import _machine

    single_steps, batched_steps = (300, 20) if quick else (3000, 150)
    out = {"what": "steps per second with random actions, 20 ms control interval, default scenarios",
           "machine": _machine(), "simulator": "serial kernel (num_threads=1, the environments' default)",
           "targets": {"single_steps_per_s": TARGET_SINGLE, "batched_env_steps_per_s": TARGET_BATCHED},
           "single": {}, "batched": {}}
    for case in cases:
        out["single"][case] = _single(case, single_steps, seed)
        out["batched"][case] = _batched(case, num_envs, batched_steps, seed)
    out["meets_targets"] = {case: {"single": out["single"][case]["steps_per_s_cpu"] >= TARGET_SINGLE,
                                   "batched": out["batched"][case]["env_steps_per_s_cpu"] >= TARGET_BATCHED}
                            for case in cases}
    return out
