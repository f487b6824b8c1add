"""PettingZoo environment ``ieee37_3mt_v0``: local control agents of the DGs of case ``ieee37_3mt``.

``parallel_env(**kwargs)`` returns the ParallelEnv, ``env(**kwargs)`` its AEC form; the options
are those of :class:`dgenv.envs.dg_parallel.DGParallelEnv` (``docs/environments.md``).
"""

from .defaults import ENVS
from .dg_parallel import DGParallelEnv, make_aec

INFO = ENVS["ieee37_3mt"]


class IEEE37ThreeMTEnv(DGParallelEnv):
    __doc__ = f"{INFO.title}: one agent per DG (see DGParallelEnv)."
    CASE = INFO.case
    metadata = {**DGParallelEnv.metadata, "name": INFO.name}


metadata = IEEE37ThreeMTEnv.metadata


def parallel_env(**kwargs) -> IEEE37ThreeMTEnv:
    """The parallel environment (keyword options: DGParallelEnv)."""
    return IEEE37ThreeMTEnv(**kwargs)


def raw_env(**kwargs):
    """The AEC environment without wrappers (PettingZoo's parallel_to_aec of :func:`parallel_env`)."""
    return make_aec(parallel_env(**kwargs), wrap=False)


def env(**kwargs):
    """The AEC environment: PettingZoo's parallel_to_aec of :func:`parallel_env`, order enforced."""
    return make_aec(parallel_env(**kwargs))
