"""The environment options: one table, :data:`OPTIONS`, read by the environments and the docs.

Every keyword option of the environments (``parallel_env``, ``env``, ``gym.make``,
``gym.make_vec``, :class:`~dgenv.envs.vector.DGVectorEnv`) is one :class:`Option` row: its
name, the values it takes, its default, its unit, its meaning, the task versions (0, 1) and
the environment kinds (``parallel``: the PettingZoo parallel and AEC environments;
``centralised``: :class:`~dgenv.envs.centralised.CentralisedEnv`, ``gym.make``; ``vector``:
:class:`~dgenv.envs.vector.DGVectorEnv`, ``gym.make_vec``) that accept it.

Read from it:

- :class:`~dgenv.envs.core.EnvConfig`'s field defaults and :class:`~dgenv.envs.reward.RewardWeights`'
  defaults (:data:`DEFAULTS`);
- ``dgenv.envs.dg_parallel._OPTIONS`` (the v0 options every kind accepts, in table order: the
  keyword options of ``make_config`` and the list its unknown-option ``TypeError`` prints);
- the v1 options and defaults of :func:`dgenv.envs.v1.make_config_v1` (:data:`V0_ONLY`,
  :data:`V1_DEFAULTS`);
- the ``## Arguments`` section of every task module's docstring (:mod:`dgenv.envs.task_docs`)
  and the options table of ``docs/environments.md`` (:func:`markdown_table`, written by
  ``scripts/env_docs.py``).

The values are checked where they are used (``EnvConfig.__post_init__``, ``RewardWeights``,
``make_config``, ``make_config_v1``, ``DGVectorEnv``); each error names the field.

Per-case defaults (``w_speed`` on the ship, ``reward_scale``) stay with the module that applies
them (:data:`dgenv.envs.reward.CASE_W_SPEED`, :data:`dgenv.envs.cost_reward.REWARD_SCALE`):
the row names that mapping in ``per_case`` and keeps the value used elsewhere in ``default``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

KINDS = ("parallel", "centralised", "vector")
VERSIONS = (0, 1)
SAME = object()                 # Option.v1_default: v1 uses the v0 default

CONTROL_INTERVAL_S = 0.02
HORIZON_S = 5.0


@dataclass(frozen=True)
class Option:
    """One environment option (module docstring).

    ``type`` says which values are accepted (text); ``default`` is the value in force when the
    option is not given (v0); ``default_text`` replaces it where the default is a rule, not a
    value; ``per_case`` names a ``module.MAPPING`` of per-case defaults that override
    ``default``; ``unit`` is the physical unit ("" for dimensionless, ``-`` in the tables);
    ``meaning`` is Markdown; ``v1_default`` (a value, read by ``make_config_v1``) and
    ``v1_default_text`` (its text, or the rule where v1's default is not a value) give the v1
    default where it differs.
    """

    name: str
    type: str
    default: object
    unit: str
    meaning: str
    versions: tuple = VERSIONS
    kinds: tuple = KINDS
    default_text: str = None
    per_case: str = None
    v1_default: object = SAME
    v1_default_text: str = None

    def per_case_defaults(self) -> dict:
        """``{case: default}`` of the cases whose default differs from :attr:`default`."""
        if self.per_case is None:
            return {}
        module, attr = self.per_case.rsplit(".", 1)
        table = getattr(importlib.import_module(module), attr)
        return {case: v for case, v in table.items() if v != self.default}

    def default_for(self, version: int, case: str = None) -> str:
        """The default as Markdown text, in ``version`` (and, with ``case``, for that case)."""
        if version == 1 and self.differs_in_v1():
            return self.v1_default_text or _value(self.v1_default)
        if self.default_text is not None:
            return self.default_text
        per = self.per_case_defaults()
        if case is not None:
            return _value(per.get(case.split("@")[0], self.default))
        text = _value(self.default)
        if per:
            text += "; " + ", ".join(f"`{c}`: {_value(v)}" for c, v in per.items())
        return text

    def differs_in_v1(self) -> bool:
        """Whether the v1 default differs from v0's (a value, or a rule given as text)."""
        return self.v1_default is not SAME or self.v1_default_text is not None

    def accepted_by(self) -> str:
        """Versions and kinds as Markdown text (the docs table's column)."""
        versions = ", ".join(f"v{v}" for v in self.versions)
        kinds = "every kind" if self.kinds == KINDS else ", ".join(self.kinds)
        return f"{versions}; {kinds}"


def _value(v) -> str:
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, float) and v >= 1e4:
        return f"`{v:.0e}`".replace("e+0", "e")
    return f"`{v!r}`"


_W = "reward weight (v0 reward, `dgenv.envs.reward`): "
OPTIONS = (
    Option("scenarios", "None, str, Scenario, dict or list of them", None, "",
           "the episodes' scenarios: a named set of `dgenv.scenario_sets` (`\"train\"`, `\"val\"`, `\"test\"`, ...), "
           "a `Scenario` (or its dict), or a list of them; one is drawn per episode, seeded by `reset(seed=...)`",
           default_text="the case's default list"),
    Option("action_mode", "str", "discrete", "",
           "`\"discrete\"` (settings tables) or `\"continuous\"` (the controller parameters scaled to [-1, 1])"),
    Option("settings", "None, path, dict or SettingsTable", None, "",
           "the discrete settings: a settings JSON file / dict / `SettingsTable`, or a GPSO design file "
           "(`dgenv.envs.settings`)", default_text="the default table",
           v1_default_text="the v1 table of `dgenv.envs.pss_table` (the case's GPSO designs)"),
    Option("initial_setting", "int", 1, "",
           "setting in force at reset (discrete mode; 1 = the case's own controller)"),
    Option("continuous_bounds", "None or dict", None, "",
           "`{model: ((name, low, high), ...)}` for `\"IEEEST\"` and/or `\"SOFC\"` (continuous mode)",
           default_text="`dgenv.envs.settings.CONTINUOUS_BOUNDS`"),
    Option("control_interval", "float", CONTROL_INTERVAL_S, "s", "time between actions (at most 1 s)"),
    Option("horizon", "float", HORIZON_S, "s", "episode length (a multiple of the control interval)"),
    Option("max_cycles", "int", None, "control intervals",
           "the episode length in control intervals (PettingZoo's option): `horizon = max_cycles * "
           "control_interval` (rounded to 12 decimals); given with `horizon`, the two must agree "
           "(else `ValueError` naming both)",
           default_text=f"`horizon / control_interval` ({round(HORIZON_S / CONTROL_INTERVAL_S)})"),
    Option("obs_window", "int", 5, "samples", "samples per measured quantity in the local observation (1-1000)"),
    Option("obs_sample_period", "None or float", None, "s",
           "spacing of the window's samples (divides the control interval)",
           default_text="the control interval"),
    Option("emergency_obs", "bool", False, "",
           "add the other agents' LES and the GES to each local observation"),
    Option("allow_reconnect", "bool", False, "",
           "disconnected agents stay in the episode and may reconnect (after `reconnect_delay`, "
           "through the IEEE 1547-2018 synchro-check)", v1_default=True),
    Option("allow_disconnect", "bool", True, "",
           "False: settings only, no DG disconnects: the disconnect action is masked (taken anyway, it is "
           "ignored, the setting in force kept, and flagged `invalid_action`); in continuous mode the breaker "
           "channel is ignored"),
    Option("isolate", "bool", False, "",
           "True (discrete mode with `allow_disconnect=True`, a case with a bus-tie: the ship): one more breaker "
           "choice, the last, that disconnects the DG and opens the bus-tie in the same instant; legal while the "
           "DG may disconnect and the tie is closed (the other side keeps its generator)",
           v1_default=True, v1_default_text="`True` on `aens` in discrete mode with `allow_disconnect=True`, "
                                            "else `False`"),
    Option("reconnect_delay", "float", 0.1, "s",
           "shortest time a DG stays disconnected before it may reconnect"),
    Option("v_collapse", "float", 0.5, "pu",
           "voltage collapse: a connected DG's terminal voltage below `v_collapse` (0-2 pu) for `t_collapse`"),
    Option("t_collapse", "float", 1.0, "s", "time below `v_collapse` that ends the episode as a voltage collapse"),
    Option("los_deg", "float", 180.0, "deg",
           "loss of synchronism: two connected machines of one island (or a machine and the infinite bus) "
           "further apart than this"),
    Option("f_limits_hz", "None or (float, float)", (56.5, 62.0), "Hz",
           "frequency out of range: a connected DG's speed outside `(low, high)` for more than `t_freq` "
           "(None disables)"),
    Option("t_freq", "float", 0.16, "s", "time outside `f_limits_hz` that ends the episode"),
    Option("agent_death", "bool", True, "",
           "False: a disconnected agent stays in `env.agents` until the episode ends (actions masked to "
           "\"keep\", reward 0)", v1_default=False),
    Option("failure_shared", "bool", False, "",
           "False: a failure charges `w_instability` only to the agents connected during the failing interval; "
           "True: to every agent of the episode, tripped ones included (the cooperative failure penalty), which "
           "needs `agent_death=False` (or `allow_reconnect=True`)",
           versions=(0,)),
    Option("dt", "None or float", None, "s",
           "integration step (at most 0.05 s, dividing the sample period)",
           default_text="`engine.choose_step`, reduced until it divides the sample period"),
    Option("num_threads", "int", 1, "",
           "1: the simulator kernel runs in the calling thread; more: numba's thread pool with that many "
           "threads (at most `NUMBA_NUM_THREADS`), the same results",
           default_text="1; the vector env: `NUMBA_NUM_THREADS` (every core)"),
    Option("w_speed", "float", 1e4, "1/(pu^2 s)",
           _W + "per unit of the speed integral `J_LCA` (dissertation eq. 4.7) while connected",
           versions=(0,), per_case="dgenv.envs.reward.CASE_W_SPEED"),
    Option("w_disconnect", "float", 1.0, "", _W + "in the interval a DG disconnects", versions=(0,)),
    Option("w_offline", "float", 1.0, "1/s",
           _W + "per second a DG is offline (the rest of the horizon when the disconnection is final)",
           versions=(0,)),
    Option("w_voltage", "float", 10.0, "1/s",
           _W + "per second outside the IEEE 1547-2018 ride-through envelope", versions=(0,)),
    Option("w_instability", "float", 10.0, "", _W + "when the episode fails", versions=(0,)),
    Option("reward_scale", "float", 0.05, "kWh",
           "episode cost (kWh-equivalent) per reward unit (v1 reward, `dgenv.envs.cost_reward`)",
           versions=(1,), per_case="dgenv.envs.cost_reward.REWARD_SCALE"),
    Option("render_mode", "None or str", None, "",
           "`\"rgb_array\"` (`render()` returns a frame) or `\"human\"` (a matplotlib window)",
           kinds=("parallel", "centralised")),
    Option("num_envs", "int", 64, "", "episodes advanced together (`gym.make_vec(..., num_envs=N)`)",
           kinds=("vector",)),
    Option("max_episode_steps", "None or int", None, "control intervals",
           "truncation after that many steps, as Gymnasium's `TimeLimit` (`gym.make` adds the `TimeLimit` "
           "wrapper itself)", kinds=("vector",)),
)

BY_NAME = {o.name: o for o in OPTIONS}
DEFAULTS = {o.name: o.default for o in OPTIONS}
V0_ONLY = tuple(o.name for o in OPTIONS if o.versions == (0,))
V1_DEFAULTS = {o.name: o.v1_default for o in OPTIONS if o.v1_default is not SAME}


def accepted(version: int = None, kind: str = None) -> tuple:
    """Names of the options that ``version`` and ``kind`` accept (None: any), in table order."""
    return tuple(o.name for o in OPTIONS if (version is None or version in o.versions)
                 and (kind is None or kind in o.kinds))


def markdown_table() -> str:
    """The options table of ``docs/environments.md`` (``scripts/env_docs.py`` writes it there)."""
    rows = ["| option | type | default | unit | accepted by | meaning |", "| --- | --- | --- | --- | --- | --- |"]
    for o in OPTIONS:
        default = o.default_for(0)
        if o.differs_in_v1():
            default += f" (v1: {o.default_for(1)})"
        rows.append(f"| `{o.name}` | {o.type} | {default} | {o.unit or '-'} | {o.accepted_by()} | {o.meaning} |")
    return "\n".join(rows) + "\n"


__all__ = ["BY_NAME", "DEFAULTS", "KINDS", "OPTIONS", "Option", "V0_ONLY", "V1_DEFAULTS", "accepted",
           "markdown_table"]
