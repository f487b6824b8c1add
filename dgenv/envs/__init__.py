"""Reinforcement-learning environments of the dgenv cases (``docs/environments.md``).

PettingZoo (one agent per DG, the library's own idiom)::

    from dgenv.envs import ieee37_3mt_v0
    env = ieee37_3mt_v0.parallel_env()          # ParallelEnv; ieee37_3mt_v0.env() is the AEC form
    obs, infos = env.reset(seed=0)

Modules: ``ieee37_2mt_v0``, ``ieee37_3mt_v0``, ``ieee37_3mt_ends_v0``, ``ieee37_mt_sofc_v0``,
``aens_v0``, and the v1 tasks ``ieee37_2mt_v1``, ``ieee37_3mt_v1``, ``ieee37_3mt_ends_v1``,
``ieee37_mt_sofc_v1``, ``aens_v1`` (every DG agent also sets its power and voltage references;
the reward is the episode cost). There is no file per task: each task module is made on import
from its case's profile (``dgenv.cases.profiles``) by :func:`dgenv.envs.task_modules.task_module`,
so a case with a profile has its tasks.

Gymnasium (a centralised single agent; registered when this package is imported)::

    import gymnasium as gym, dgenv.envs
    env = gym.make("dgenv/IEEE37-3MT-v0")
    vec = gym.make_vec("dgenv/IEEE37-3MT-v0", num_envs=64, vectorization_mode="vector_entry_point")

Ids: ``dgenv/IEEE37-2MT-v0``, ``dgenv/IEEE37-3MT-v0``, ``dgenv/IEEE37-3MT-ENDS-v0``,
``dgenv/IEEE37-MT-SOFC-v0``, ``dgenv/AENS-v0`` (``gym.make("dgenv.envs:dgenv/AENS-v0")`` imports
this package first), and the same with ``-v1``.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys

from .defaults import ENVS, ENVS_V1, default_scenarios, info_for


class _TaskModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Makes ``dgenv.envs.<case>_v<N>`` on import from the task's profile (no file per task)."""

    def __init__(self):
        self.tasks = {f"{__name__}.{info.name}": info for info in list(ENVS.values()) + list(ENVS_V1.values())}

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in self.tasks:
            return None
        return importlib.util.spec_from_loader(fullname, self, origin="dgenv.cases.profiles")

    def create_module(self, spec):
        return None

    def exec_module(self, module):
        from ..cases.profiles import profile
        from .task_modules import task_module

        info = self.tasks[module.__name__]
        module.__dict__.update(task_module(info.case, profile(info.case).env_class_name(info.version), info.version))


if not any(isinstance(f, _TaskModules) for f in sys.meta_path):
    sys.meta_path.append(_TaskModules())

GYM_IDS = tuple(info.gym_id for info in ENVS.values())
GYM_IDS_V1 = tuple(info.gym_id for info in ENVS_V1.values())
_ENTRY = {0: ("dgenv.envs.centralised:CentralisedEnv", "dgenv.envs.vector:DGVectorEnv"),
          1: ("dgenv.envs.v1:CentralisedEnvV1", "dgenv.envs.v1:DGVectorEnvV1")}


def register_envs() -> None:
    """Register the Gymnasium ids of the v0 and v1 tasks (idempotent)."""
    import gymnasium

    for info in list(ENVS.values()) + list(ENVS_V1.values()):
        if info.gym_id in gymnasium.registry:
            continue
        entry, vector = _ENTRY[info.version]
        gymnasium.register(id=info.gym_id, entry_point=entry, vector_entry_point=vector, kwargs={"case": info.case},
                           disable_env_checker=False)


def make_parallel(name: str, **kwargs):
    """The PettingZoo parallel environment named by a case, module name or Gymnasium id."""
    import importlib

    info = info_for(name)
    return importlib.import_module(f"{__name__}.{info.name}").parallel_env(**kwargs)


register_envs()

__all__ = ["ENVS", "ENVS_V1", "GYM_IDS", "GYM_IDS_V1", "default_scenarios", "info_for", "make_parallel",
           "register_envs"]
