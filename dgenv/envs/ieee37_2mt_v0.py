"""PettingZoo environment ``ieee37_2mt_v0``: local control agents of the DGs of case ``ieee37_2mt``.

``parallel_env(**kwargs)`` returns the ParallelEnv, ``env(**kwargs)`` its AEC form; the options
are those of :class:`dgenv.envs.dg_parallel.DGParallelEnv` (``docs/environments.md``).
"""

from .defaults import ENVS
from .dg_parallel import DGParallelEnv, make_aec

INFO = ENVS["ieee37_2mt"]


class IEEE37TwoMTEnv(DGParallelEnv):
    __doc__ = f"{INFO.title}: one agent per DG (see DGParallelEnv)."
    CASE = INFO.case
    metadata = {**DGParallelEnv.metadata, "name": INFO.name}


metadata = IEEE37TwoMTEnv.metadata


def parallel_env(**kwargs) -> IEEE37TwoMTEnv:
    """The parallel environment (keyword options: DGParallelEnv)."""
    return IEEE37TwoMTEnv(**kwargs)


def raw_env(**kwargs):
    """The AEC environment without wrappers (PettingZoo's parallel_to_aec of :func:`parallel_env`)."""
    return make_aec(parallel_env(**kwargs), wrap=False)


def env(**kwargs):
    """The AEC environment: PettingZoo's parallel_to_aec of :func:`parallel_env`, order enforced."""
    return make_aec(parallel_env(**kwargs))
