"""The :class:`Policy` protocol every policy of :mod:`dgenv.policies` satisfies, and
:class:`EnvPolicy`, the base of the built-in policies that think in v0's discrete actions."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """A controller of every DG agent of one PettingZoo parallel environment (``make_parallel``).

    ``mode``: the action mode of the environment the policy runs in: ``"discrete"`` or
    ``"continuous"`` (``make_parallel(..., action_mode=mode)``), ``"mas"`` (the reference
    agents' own continuous-mode environment, :func:`dgenv.agents_reference.mas_env`) or None (either
    mode: the policy reads the environment's, as ``dgenv play``'s ``keep`` does).

    ``env_options``: further ``make_parallel`` options the policy needs (``{}`` for the
    built-in ones; a learned policy's ``allow_disconnect`` / ``isolate`` as trained,
    :data:`dgenv.policies.learned.POLICY_ENV_OPTIONS`). Whoever runs the policy builds the
    environment with ``mode`` and these options.

    ``start(env, infos, index)``: called once per episode, after ``env.reset`` and before the
    first call, with the environment (the parallel env; ``env.unwrapped.core`` is its episode
    core), the reset's ``infos`` (per agent: ``action_mask``, ``connected``, ``scenario``, ...)
    and the episode's index in the run (0, 1, ...: a seeded policy draws from it, so results do
    not depend on the run order). It may raise ``ValueError`` naming a mismatch between the
    policy and the environment (observation or action spaces, agents, settings).

    ``__call__(obs, infos) -> {agent: action}``: once per control interval (``cfg.control_interval``
    s of simulated time), with the observations and infos of the agents still acting (the
    previous step's, or the reset's at the first interval); returns one action per agent of
    ``obs`` in the environment's action space: v0 discrete an ``int`` (0 keep, ``k = 1..K``
    setting ``k - 1``, ``K + 1`` disconnect, ...), v1 discrete four ``int64`` components
    ``[pss, fuel, vref, breaker]``, continuous a ``float32`` vector in ``[-1, 1]`` (v0
    ``P + 1``: the scaled controller parameters, then the breaker; v1 ``P + 3``, the layout of
    ``docs/environments.md``).
    Observations are the normalised channels of :mod:`dgenv.envs.observation` (terminal voltage
    ``(V - 1 pu) / 0.1 pu``, speed deviation ``(omega - 1 pu) / 0.01 pu``, power in pu of the
    DG's rating, ...).
    """

    mode: str | None
    env_options: dict

    def start(self, env, infos: dict, index: int) -> None:
        ...

    def __call__(self, obs: dict, infos: dict) -> dict:
        ...


class EnvPolicy:
    """Base of the built-in environment policies: ``start`` at reset, ``__call__`` every interval
    (:class:`Policy`; ``mode`` ``"discrete"``, no extra ``env_options``).

    The built-in policies think in v0's discrete actions (0 keep, ``k = 1..K`` setting ``k - 1``,
    ``K + 1`` disconnect); :meth:`_legal` turns one into the action of the task the policy runs
    in: itself on v0, ``[pss, 0, 0, 0]`` or ``[0, 0, 0, 1]`` (the power and voltage references held)
    on v1, keep where the mask forbids it.
    """

    mode = "discrete"
    env_options = {}

    def start(self, env, infos, index: int) -> None:
        self.env = env
        core = env.unwrapped.core
        self.v1 = getattr(core, "version", 0) == 1
        self.K = core.K

    def _legal(self, infos, agent, action: int):
        mask = infos[agent]["action_mask"]
        if not self.v1:
            return action if mask[action] else 0
        out = np.zeros(4, dtype=np.int64)
        if action == self.K + 1:
            out[3] = 1 if mask[3][1] else 0
        elif action:
            out[0] = action if mask[0][action] else 0
        return out
