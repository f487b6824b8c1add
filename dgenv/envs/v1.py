"""The v1 environments: PettingZoo, centralised Gymnasium and vector views of :class:`EpisodeCoreV1`.

Options: those of v0 (:class:`~dgenv.envs.dg_parallel.DGParallelEnv`) except the v0 reward's
(``w_speed``, ``w_disconnect``, ``w_offline``, ``w_voltage``, ``w_instability``,
``failure_shared``: the v1 reward is the episode cost), plus ``reward_scale`` (kWh per reward
unit, default :data:`dgenv.envs.cost_reward.REWARD_SCALE`). v1 defaults that differ from v0:
``allow_reconnect=True``, ``agent_death=False`` and, on a case with a bus-tie in discrete
mode, ``isolate=True``. Spaces, masks, levers and reward: ``docs/environments.md`` ("v1").
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .centralised import CentralisedEnv
from .core_v1 import EpisodeCoreV1, is_finite_scale
from .cost_reward import default_reward_scale
from .defaults import CASE_BUS_TIE, ENVS_V1
from .dg_parallel import DGParallelEnv, continuous_action, make_aec, make_config
from .reward import RewardWeights
from .vector import DGVectorEnv

V0_ONLY = tuple(RewardWeights.__dataclass_fields__) + ("failure_shared",)


def make_config_v1(case: str, render_mode, options: dict):
    """``(EnvConfig, reward_scale)`` of a v1 environment from its keyword options (module docstring)."""
    options = dict(options)
    bad = sorted(set(options) & set(V0_ONLY))
    if bad:
        raise TypeError(f"option(s) {bad} belong to the v0 reward; the v1 reward is the episode cost "
                        f"(dgenv.envs.cost): use reward_scale")
    scale = is_finite_scale(options.pop("reward_scale", default_reward_scale(case)))
    options.setdefault("allow_reconnect", True)
    options.setdefault("agent_death", False)
    if case in CASE_BUS_TIE and options.get("action_mode", "discrete") == "discrete" \
            and options.get("allow_disconnect", True) is True:
        options.setdefault("isolate", True)
    return make_config(case, render_mode, **options), scale


def multi_discrete_action(agent, action, nvec) -> np.ndarray:
    """``action`` as ``len(nvec)`` ints, each in ``[0, nvec[j])``; errors name the agent and value."""
    try:
        a = np.asarray(action)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (len(nvec),) or not (np.issubdtype(a.dtype, np.integer)):
        raise ValueError(f"actions[{agent!r}]: {action!r} is not an action of MultiDiscrete({list(nvec)}): "
                         f"expected {len(nvec)} integers [pss, fuel, vref, breaker]")
    bad = np.flatnonzero((a < 0) | (a >= nvec))
    if bad.size:
        j = int(bad[0])
        raise ValueError(f"actions[{agent!r}]: component {j} = {int(a[j])} is outside 0..{int(nvec[j]) - 1}")
    return a.astype(np.int64)


def joint_spaces_v1(core):
    """``(observation_space, action_space)`` of the centralised v1 view: MultiDiscrete of every
    agent's four components, or a Box of the agents' ``P_a + 3`` channels, in agent order."""
    obs = spaces.Box(-10.0, 10.0, (core.spec.state_size,), np.float32)
    if core.discrete:
        return obs, spaces.MultiDiscrete(np.tile(core.nvec, core.A))
    return obs, spaces.Box(-1.0, 1.0, (int((core.P + 3).sum()),), np.float32)


def split_joint_v1(core, action, n: int = None, name="action") -> np.ndarray:
    """A joint v1 action as the core's rows: ``(A, 4)`` ints or ``(A, Pmax + 3)``; with ``n``,
    ``n`` joint actions (the vector env) as ``(n, A, ...)``."""
    A = core.A
    lead = () if n is None else (n,)
    if core.discrete:
        a = np.asarray(action)
        if a.shape != lead + (4 * A,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{name}: expected integers of shape {lead + (4 * A,)} "
                             f"(MultiDiscrete({list(core.nvec)} * {A})), got {a.dtype} array of shape {a.shape}")
        a = a.reshape(lead + (A, 4))
        if (a < 0).any() or (a >= core.nvec).any():
            raise ValueError(f"{name}: component values must be in 0..nvec - 1 with nvec {list(core.nvec)}")
        return a.astype(np.int64)
    x = np.asarray(action, dtype=float)
    size = int((core.P + 3).sum())
    if x.shape != lead + (size,):
        raise ValueError(f"{name}: shape {x.shape}, expected {lead + (size,)}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: non-finite value(s)")
    if np.any(np.abs(x) > 1.0 + 1e-6):
        raise ValueError(f"{name}: values must lie in [-1, 1]")
    x = np.clip(x, -1.0, 1.0)
    out = np.zeros(lead + (A, core.Pmax + 3))
    k = 0
    for a in range(A):
        p = int(core.P[a])
        out[..., a, :p] = x[..., k:k + p]
        out[..., a, core.Pmax:] = x[..., k + p:k + p + 3]
        k += p + 3
    return out


class DGParallelEnvV1(DGParallelEnv):
    """The v1 multi-agent environment of one case (module docstring, ``docs/environments.md``)."""

    metadata = {**DGParallelEnv.metadata, "name": "dgenv_v1"}

    def _make_core(self, case, render_mode, options):
        cfg, scale = make_config_v1(case, render_mode, options)
        return cfg, EpisodeCoreV1(cfg, 1, scale)

    def _action_spaces(self) -> dict:
        core = self.core
        if core.discrete:
            return {a: spaces.MultiDiscrete(core.nvec.copy()) for a in self.possible_agents}
        return {a: spaces.Box(-1.0, 1.0, (int(core.P[i]) + 3,), np.float32) for i, a in enumerate(self.possible_agents)}

    def _action_buffer(self) -> np.ndarray:
        c = self.core
        return np.zeros((1, c.A, 4), dtype=np.int64) if c.discrete else np.zeros((1, c.A, c.Pmax + 3))

    def _put_action(self, act, i: int, agent, action) -> None:
        core = self.core
        if core.discrete:
            act[0, i] = multi_discrete_action(agent, action, core.nvec)
        else:
            p = int(core.P[i])
            x = continuous_action(agent, action, p + 3)
            act[0, i, :p] = x[:p]
            act[0, i, core.Pmax:] = x[p:]

    def setting_names(self, agent) -> list:
        """Names of ``agent``'s PSS settings; ``pss`` component ``k + 1`` applies setting ``k``."""
        return self.core.table.names(agent)


class CentralisedEnvV1(CentralisedEnv):
    """The centralised v1 view (``dgenv/<CASE>-v1``): joint actions of every agent's components;
    reward minus the episode cost's increment / ``reward_scale``."""

    PARALLEL = DGParallelEnvV1

    def _joint_spaces(self):
        return joint_spaces_v1(self.core)

    def _split(self, action):
        return split_joint_v1(self.core, action)

    def _agent_action(self, row, i: int):
        if self.core.discrete:
            return row[i]
        p = int(self.core.P[i])
        return np.concatenate([row[i, :p], row[i, self.core.Pmax:]])


class DGVectorEnvV1(DGVectorEnv):
    """``num_envs`` centralised v1 episodes advanced together (``DGVectorEnv``, v1 actions)."""

    def _make_core(self, case, options):
        cfg, scale = make_config_v1(case, None, options)
        return cfg, EpisodeCoreV1(cfg, self.num_envs, scale)

    def _joint_spaces(self):
        return joint_spaces_v1(self.core)

    def _actions(self, actions) -> np.ndarray:
        return split_joint_v1(self.core, actions, n=self.num_envs, name="actions")


_TASK_DOC = '''PettingZoo environment ``{name}``: every DG agent of case ``{case}`` sets, each control
interval, its stabiliser, its prime mover's power reference, its exciter's voltage reference and
its breaker; the reward is the episode cost (``docs/environments.md``, "v1").

``parallel_env(**kwargs)`` returns the ParallelEnv, ``env(**kwargs)`` its AEC form; the
centralised Gymnasium view is ``gym.make("{gym_id}")`` (and ``gym.make_vec``).

## Agents

{agents}

## Action space

Discrete mode (default): ``MultiDiscrete([K + 1, 6, 5, {n_breaker}])`` per agent, ``[pss, fuel, vref, breaker]``:

- ``pss``: 0 keep, ``k`` = 1..K apply setting ``k - 1``; {pss_table};
- ``fuel``: 0 hold, 1 the pre-fault power reference, 2-4 run back to 75 / 50 / 25 % of it,
  5 the floor; the reference moves at most at the turbine's rate (``dgenv.envs.levers``; on a
  microturbine the load-following PI's fuel ceiling ``LFPI.umax`` follows it);
- ``vref``: 0 hold, 1-4 the voltage reference at +0, +0.05, +0.10, +0.15 pu over the case's;
- ``breaker``: 0 keep, 1 disconnect, 2 reconnect (IEEE 1547-2018 synchro-check){breaker_extra}.

Masks: ``infos[agent]["action_mask"]`` is a tuple of four int8 arrays (one per component,
as ``MultiDiscrete.sample(mask=...)`` takes them); ``infos[agent]["action_mask_flat"]`` their
concatenation. Continuous mode: ``Box(-1, 1, (P + 3,))``: the PSS (``Ks, gamma, sigma``) or
fuel-cell PI parameters scaled within their bounds, the fuel target (-1 floor, +1 pre-fault),
the voltage offset (-1: +0, +1: +0.15 pu), the breaker channel (> 0.5 open, < -0.5 close).

## Observation space

The v0 local observation with the setting block followed by two channels, ``fuel`` (the power
reference in force, -1 at the floor, +1 at the pre-fault value) and ``vref`` (the offset in
force, -1 at +0, +1 at +0.15 pu): ``Box(-10, 10, (4 W + 2 + K + 2,))`` (``{obs_size}`` by default).

## Rewards

Minus the increment of the episode cost of ``dgenv.envs.cost`` over the interval /
``reward_scale`` (default {reward_scale} kWh per unit): each agent pays its own DG's lost
generation (to the horizon, refunded on reconnection), the increment of its J term
``min(w_j J_LCA, w_gen P0 H)`` and its ride-through trip charge, plus the team's load not served
and a failure's losses (every DG still connected and the blackout's load, to the horizon)
(``dgenv.envs.cost_reward``).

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
'''


def task_module(case: str, class_name: str, agents: str, pss_table: str, obs_size: int) -> dict:
    """The public names of a v1 task module (its docstring, env class, ``metadata``,
    ``parallel_env``, ``raw_env``, ``env``) for ``case``; the module passes the facts that
    differ between cases: the agents' description, the PSS table and the default observation size."""
    info = ENVS_V1[case]
    tie = case in CASE_BUS_TIE
    doc = _TASK_DOC.format(
        name=info.name, case=case, gym_id=info.gym_id, agents=agents, n_breaker=4 if tie else 3,
        pss_table=pss_table, obs_size=obs_size, reward_scale=default_reward_scale(case),
        breaker_extra=(", 3 isolate; ``isolate`` on by default (discrete mode): breaker choice 3 disconnects "
                       "the generator and opens the bus-tie" if tie else "; no ``isolate`` (no bus-tie)"))
    cls = type(class_name, (DGParallelEnvV1,), {
        "__doc__": f"{info.title}, v1 task: one agent per DG (see DGParallelEnvV1 and the module docstring).",
        "CASE": case, "metadata": {**DGParallelEnvV1.metadata, "name": info.name},
        "__module__": f"{__package__}.{info.name}", "__qualname__": class_name})

    def parallel_env(**kwargs):
        """The parallel environment (keyword options: module docstring)."""
        return cls(**kwargs)

    def raw_env(**kwargs):
        """The AEC environment without wrappers (PettingZoo's parallel_to_aec of :func:`parallel_env`)."""
        return make_aec(parallel_env(**kwargs), wrap=False)

    def env(**kwargs):
        """The AEC environment: PettingZoo's parallel_to_aec of :func:`parallel_env`, order enforced."""
        return make_aec(parallel_env(**kwargs))

    return {"__doc__": doc, "INFO": info, class_name: cls, "metadata": cls.metadata,
            "parallel_env": parallel_env, "raw_env": raw_env, "env": env}
