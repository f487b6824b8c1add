"""GPSO speed (``dgenv bench --gpso``): the full GPSO design of three PSSs on ``ieee37_3mt`` and
one generation's batched evaluation against scoring its particles one by one."""

from __future__ import annotations

import time

import numpy as np

from .common import machine


def gpso_bench(n_particles: int = 50, max_iter: int = 50, seed: int = 0, progress: bool = False) -> dict:
    """The GPSO speed case: three PSSs (18 parameters) on ``ieee37_3mt`` for one 5 s
    disturbance (150 ms fault at bus 4, line 4-5 kept), 50 particles, up to 50 generations.

    Reports the full design's wall time and, for one generation of the same swarm, the time of
    the batched evaluation against scoring the particles one by one (the speed-up).
    """
    from ..baselines.gpso import GPSOProblem, PSSDesign, design
    from ..scenarios import Scenario, fault

    scn = Scenario("bench", "ieee37_3mt", (fault(4, 5, 0.1, 0.25, "keep"),))
    problem = GPSOProblem(scn, [PSSDesign(g) for g in ("MT1", "MT2", "MT3")])
    rng = np.random.default_rng(seed)
    lo, hi = problem.bounds[:, 0], problem.bounds[:, 1]
    X = lo + rng.random((n_particles, problem.n_dims)) * (hi - lo)
    problem.evaluate(X[:2])                                      # compile
    t0 = time.perf_counter()
    batched = problem.evaluate(X)
    t_batched = time.perf_counter() - t0
    t0 = time.perf_counter()
    single = [problem.evaluate(X[k:k + 1]) for k in range(n_particles)]
    t_single = time.perf_counter() - t0
    same = all((s.feasible[0] == batched.feasible[k]) and (not s.feasible[0] or abs(s.J[0] - batched.J[k])
                                                          <= 1e-9 * abs(batched.J[k])) for k, s in enumerate(single))
    t0 = time.perf_counter()
    res = design(problem, n_particles=n_particles, max_iter=max_iter, seed=seed, progress=progress)
    return {"scenario": "ieee37_3mt, 150 ms fault at bus 4 (line 4-5 kept), 5 s; 3 PSS x 6 parameters",
            "machine": machine(), "n_particles": n_particles, "max_iter": max_iter,
            "design_wall_s": time.perf_counter() - t0, "generations": res.pso["iterations"],
            "stop_reason": res.pso["stop_reason"], "J": res.J, "J_case_settings": res.baseline["J"],
            "generation_batched_s": t_batched, "generation_one_by_one_s": t_single,
            "speedup_batched": t_single / t_batched, "batched_equals_one_by_one": bool(same)}
