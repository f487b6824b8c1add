"""The validation evaluation every trainer runs: a policy on the first ``n`` scenarios of a frozen
set, with the benchmark's own episode loop and metrics, so that a trainer's learning curve and
``dgenv benchmark``'s tables measure the same thing.

``EVAL_FIELDS`` are the columns of a trainer's ``eval.csv`` (one row per evaluation), which
``dgenv study`` reads for its learning curves: ``agent_steps`` (agent-steps trained so far),
``wall_s`` (seconds since training started), then :func:`dgenv.policy_benchmark.summarise`'s
``cost_mean`` (episode cost, kWh-equivalent, ``docs/benchmark.md``), ``secure_share``,
``stable_share``, ``j_lca_mean`` (pu^2 s) and ``return_mean``. Decisions made during training
(the best checkpoint) use the ``val`` set only.
"""

from __future__ import annotations

EVAL_FIELDS = ("agent_steps", "wall_s", "episodes", "cost_mean", "secure_share", "stable_share", "j_lca_mean",
               "return_mean")


def evaluate_policy(policy, env_name: str, scenarios="val", n: int = None, seed: int = 0) -> dict:
    """``policy`` (a benchmark policy: :data:`dgenv.policies.registry.LEARNED_LOADERS`, or a built-in from
    :func:`dgenv.policies.make_policy`) on the first ``n`` scenarios (all when None) of set
    ``scenarios`` of task ``env_name``, in the environment the benchmark would give it (its
    ``env_options``, ``agent_death=False``); returns :func:`dgenv.policy_benchmark.summarise`'s row."""
    from ...envs import info_for, make_parallel
    from ...policy_benchmark import evaluate, summarise
    from ...scenarios import get_set

    info = info_for(env_name)
    scns = list(get_set(scenarios, info.case))
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"n: must be a positive integer or None, got {n!r}")
        scns = scns[:n]
    if policy.mode == "mas":
        from dgenv.agents_reference import mas_env

        env = mas_env(info.case, scns)
    else:
        env = make_parallel(info.name, scenarios=scns, action_mode=policy.mode,
                            **{"agent_death": False, **dict(getattr(policy, "env_options", {}))})
    try:
        return summarise(evaluate(env, policy, scns, seed, None, getattr(policy, "name", "policy")), seed)
    finally:
        env.close()
