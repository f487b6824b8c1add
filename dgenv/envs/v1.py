"""The v1 environments: PettingZoo, centralised Gymnasium and vector views of :class:`EpisodeCoreV1`.

Options: the v1 rows of :data:`dgenv.envs.options.OPTIONS`: v0's except the v0 reward's
(:data:`~dgenv.envs.options.V0_ONLY`, which raise ``TypeError``: the v1 reward is the episode
cost), plus ``reward_scale``; the v1 defaults that differ from v0 are
:data:`~dgenv.envs.options.V1_DEFAULTS` (``isolate`` only on a case with a bus-tie in discrete
mode with ``allow_disconnect=True``). Spaces, masks, levers and reward: ``docs/environments.md``
("v1") and the task modules' docstrings (:func:`dgenv.envs.task_modules.task_module`)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from .centralised import CentralisedEnv
from .core_v1 import EpisodeCoreV1, is_finite_scale
from .cost_reward import default_reward_scale
from .defaults import CASE_BUS_TIE
from .dg_parallel import DGParallelEnv, continuous_action, make_config
from .options import DEFAULTS, V0_ONLY, V1_DEFAULTS
from .vector import DGVectorEnv


def make_config_v1(case: str, render_mode, options: dict):
    """``(EnvConfig, reward_scale)`` of a v1 environment from its keyword options (module docstring)."""
    options = dict(options)
    bad = sorted(set(options) & set(V0_ONLY))
    if bad:
        raise TypeError(f"option(s) {bad} belong to the v0 reward; the v1 reward is the episode cost "
                        f"(dgenv.envs.cost): use reward_scale")
    scale = is_finite_scale(options.pop("reward_scale", default_reward_scale(case)))
    options.setdefault("allow_reconnect", V1_DEFAULTS["allow_reconnect"])
    options.setdefault("agent_death", V1_DEFAULTS["agent_death"])
    if case in CASE_BUS_TIE and options.get("action_mode", DEFAULTS["action_mode"]) == "discrete" \
            and options.get("allow_disconnect", DEFAULTS["allow_disconnect"]) is True:
        options.setdefault("isolate", V1_DEFAULTS["isolate"])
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
