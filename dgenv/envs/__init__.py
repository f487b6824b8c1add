"""Reinforcement-learning environments of the dgenv cases (``docs/environments.md``).

PettingZoo (one agent per DG, the library's own idiom)::

    from dgenv.envs import ieee37_3mt_v0
    env = ieee37_3mt_v0.parallel_env()          # ParallelEnv; ieee37_3mt_v0.env() is the AEC form
    obs, infos = env.reset(seed=0)

Modules: ``ieee37_2mt_v0``, ``ieee37_3mt_v0``, ``ieee37_mt_sofc_v0``, ``aens_v0``.

Gymnasium (a centralised single agent; registered when this package is imported)::

    import gymnasium as gym, dgenv.envs
    env = gym.make("dgenv/IEEE37-3MT-v0")
    vec = gym.make_vec("dgenv/IEEE37-3MT-v0", num_envs=64, vectorization_mode="vector_entry_point")

Ids: ``dgenv/IEEE37-2MT-v0``, ``dgenv/IEEE37-3MT-v0``, ``dgenv/IEEE37-MT-SOFC-v0``,
``dgenv/AENS-v0`` (``gym.make("dgenv.envs:dgenv/AENS-v0")`` imports this package first).
"""

from __future__ import annotations

from .defaults import ENVS, default_scenarios, info_for

GYM_IDS = tuple(info.gym_id for info in ENVS.values())


def register_envs() -> None:
    """Register the four Gymnasium ids (idempotent)."""
    import gymnasium

    for info in ENVS.values():
        if info.gym_id in gymnasium.registry:
            continue
        gymnasium.register(id=info.gym_id, entry_point="dgenv.envs.centralised:CentralisedEnv",
                           vector_entry_point="dgenv.envs.vector:DGVectorEnv", kwargs={"case": info.case},
                           disable_env_checker=False)


def make_parallel(name: str, **kwargs):
    """The PettingZoo parallel environment named by a case, module name or Gymnasium id."""
    import importlib

    info = info_for(name)
    return importlib.import_module(f"{__name__}.{info.name}").parallel_env(**kwargs)


register_envs()

__all__ = ["ENVS", "GYM_IDS", "default_scenarios", "info_for", "make_parallel", "register_envs"]
