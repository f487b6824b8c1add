"""PettingZoo environment ``ieee37_2mt_v1``: every DG agent of case ``ieee37_2mt`` sets, each control
interval, its stabiliser, its prime mover's power reference, its exciter's voltage reference and
its breaker; the reward is the episode cost (``docs/environments.md``, "v1").

``parallel_env(**kwargs)`` returns the ParallelEnv, ``env(**kwargs)`` its AEC form; the
centralised Gymnasium view is ``gym.make("dgenv/IEEE37-2MT-v1")`` (and ``gym.make_vec``).

## Agents

``MT1``, ``MT2`` (microturbines: ROWEN prime mover, LFPI load-following PI, SEXS, IEEEST).

## Action space

Discrete mode (default): ``MultiDiscrete([K + 1, 6, 5, 3])`` per agent, ``[pss, fuel, vref, breaker]``:

- ``pss``: 0 keep, ``k`` = 1..K apply setting ``k - 1``; K = 8: PSS off, the case's PSS, 6 of the 17 distinct GPSO designs of each MT in ``controller_db_ieee37_2mt.json``;
- ``fuel``: 0 hold, 1 the pre-fault power reference, 2-4 run back to 75 / 50 / 25 % of it,
  5 the floor; the reference moves at most at the turbine's rate (``dgenv.envs.levers``; on a
  microturbine the load-following PI's fuel ceiling ``LFPI.umax`` follows it);
- ``vref``: 0 hold, 1-4 the voltage reference at +0, +0.05, +0.10, +0.15 pu over the case's;
- ``breaker``: 0 keep, 1 disconnect, 2 reconnect (IEEE 1547-2018 synchro-check); no ``isolate`` (no bus-tie).

Masks: ``infos[agent]["action_mask"]`` is a tuple of four int8 arrays (one per component,
as ``MultiDiscrete.sample(mask=...)`` takes them); ``infos[agent]["action_mask_flat"]`` their
concatenation. Continuous mode: ``Box(-1, 1, (P + 3,))``: the PSS (``Ks, gamma, sigma``) or
fuel-cell PI parameters scaled within their bounds, the fuel target (-1 floor, +1 pre-fault),
the voltage offset (-1: +0, +1: +0.15 pu), the breaker channel (> 0.5 open, < -0.5 close).

## Observation space

The v0 local observation with the setting block followed by two channels, ``fuel`` (the power
reference in force, -1 at the floor, +1 at the pre-fault value) and ``vref`` (the offset in
force, -1 at +0, +1 at +0.15 pu): ``Box(-10, 10, (4 W + 2 + K + 2,))`` (``32`` by default).

## Rewards

Minus the increment of the episode cost of ``dgenv.envs.cost`` over the interval /
``reward_scale`` (default 0.05 kWh per unit): each agent pays its own DG's lost
generation (to the horizon, refunded on reconnection), the increment of its J term
``min(w_j J_LCA, w_gen P0 H)`` and its ride-through trip charge, plus the team's load not served and a failure's losses (every DG
still connected and the blackout's load, to the horizon) (``dgenv.envs.cost_reward``).

## Starting state

The scenario's initialised operating point, the case's own PSS (setting 1), the references at
their pre-fault values; a scenario drawn from the list by ``reset(seed=...)``.

## Episode end

Termination on a failure (loss of synchronism, voltage collapse, frequency out of range,
divergence); truncation at the horizon (5 s, 250 intervals). Agents stay in the episode after
tripping (``agent_death=False``, ``allow_reconnect=True``).

## Arguments

The v0 options (``docs/environments.md``) except the v0 reward weights and
``failure_shared``, plus ``reward_scale``.

## Version history

- v0: one action per agent and interval: a stabiliser setting (illustrative table) or a breaker
  action; reward of ``dgenv.envs.reward``.
- v1: per agent a PSS setting from the GPSO database, a fuel runback, an exciter reference
  offset and a breaker action at once; reconnection on; reward the episode cost.
"""

from .defaults import ENVS_V1
from .v1 import DGParallelEnvV1
from .dg_parallel import make_aec

INFO = ENVS_V1["ieee37_2mt"]


class IEEE37TwoMTEnvV1(DGParallelEnvV1):
    __doc__ = f"{INFO.title}, v1 task: one agent per DG (see DGParallelEnvV1 and the module docstring)."
    CASE = INFO.case
    metadata = {**DGParallelEnvV1.metadata, "name": INFO.name}


metadata = IEEE37TwoMTEnvV1.metadata


def parallel_env(**kwargs) -> IEEE37TwoMTEnvV1:
    """The parallel environment (keyword options: module docstring)."""
    return IEEE37TwoMTEnvV1(**kwargs)


def raw_env(**kwargs):
    """The AEC environment without wrappers (PettingZoo's parallel_to_aec of :func:`parallel_env`)."""
    return make_aec(parallel_env(**kwargs), wrap=False)


def env(**kwargs):
    """The AEC environment: PettingZoo's parallel_to_aec of :func:`parallel_env`, order enforced."""
    return make_aec(parallel_env(**kwargs))
