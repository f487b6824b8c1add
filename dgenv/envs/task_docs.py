"""The docstrings of the task modules, in Gymnasium's ``cartpole.py`` layout.

:func:`task_doc` writes the documentation of one task (a case and a version, 0 or 1) with the
sections ``## Description``, ``## Action Space``, ``## Observation Space``, ``## Rewards``,
``## Starting State``, ``## Episode End``, ``## Arguments`` and ``## Version History``. The
``## Arguments`` table is :data:`dgenv.envs.options.OPTIONS` (every option the version
accepts, its default resolved for the case); the space sizes are computed from :data:`TASKS`
(agents, controller models, the v1 PSS table size ``K``) and the option defaults, and
``tests/test_env_options.py`` checks them against the environments built with default options.
:data:`TASKS` is derived from the case profiles (:data:`dgenv.cases.profiles.PROFILES`), which
hold each case's facts.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..cases.profiles import PROFILES
from .defaults import CASE_BUS_TIE, ENVS, ENVS_V1, default_scenarios
from .levers import FUEL_LEVELS, N_FUEL, N_VREF, VREF_OFFSETS
from .options import DEFAULTS, OPTIONS
from .settings import CONTINUOUS_BOUNDS, N_DEFAULT

SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
            "Arguments", "Version History")


@dataclass(frozen=True)
class TaskFacts:
    """What differs between the cases: the agents (``(id, controller model)`` in order), what
    the DGs are, the dissertation's place for the case, and the v1 PSS table (size ``k_v1`` and
    its origin, :mod:`dgenv.envs.pss_table`)."""

    agents: tuple
    dgs: str
    where: str
    k_v1: int
    pss_v1: str


TASKS = {case: TaskFacts(p.agents, p.dgs, p.where, p.k_v1,
                         p.pss_v1 + (f" in `{p.controller_db}`" if p.controller_db else ""))
         for case, p in PROFILES.items()}


def settings_count(case: str, version: int) -> int:
    """``K``: settings per agent with the default settings (v0 :mod:`~dgenv.envs.settings`, v1
    :mod:`~dgenv.envs.pss_table`)."""
    return N_DEFAULT if version == 0 else TASKS[case].k_v1


def spaces_of(case: str, version: int) -> dict:
    """The default-option spaces of a task, as text and sizes: ``agents``, ``action`` (discrete,
    per agent), ``continuous`` (``{agent: size}``), ``obs`` (local size), ``obs_continuous``
    (``{agent: size}``), ``state`` (global state size), ``joint_action`` (the centralised view's)."""
    facts = TASKS[case]
    agents = [a for a, _ in facts.agents]
    A, K, W = len(agents), settings_count(case, version), DEFAULTS["obs_window"]
    P = {a: len(CONTINUOUS_BOUNDS[m]) for a, m in facts.agents}
    extra = 0 if version == 0 else 2                    # v1: the fuel and vref channels
    base = {a: 4 * W + 2 + K + extra for a in agents}
    base_c = {a: 4 * W + 2 + P[a] + extra for a in agents}
    if version == 0:
        n = K + 2 + (1 if DEFAULTS["allow_reconnect"] else 0)
        action, joint = f"Discrete({n})", f"MultiDiscrete({[n] * A})"
        continuous = {a: P[a] + 1 for a in agents}
    else:
        nvec = [K + 1, N_FUEL, N_VREF, 4 if case in CASE_BUS_TIE else 3]
        action, joint = f"MultiDiscrete({nvec})", f"MultiDiscrete({nvec * A})"
        continuous = {a: P[a] + 3 for a in agents}
    return {"agents": agents, "K": K, "W": W, "P": P, "action": action, "joint_action": joint,
            "continuous": continuous, "obs": base[agents[0]], "obs_continuous": base_c,
            "state": sum(base.values()) + 2 * A + 3, "state_continuous": sum(base_c.values()) + 2 * A + 3}


def _channels(s: dict, version: int) -> str:
    W, K = s["W"], s["K"]
    rows = [("vt[k]", W, "terminal voltage, `(V - 1 pu) / 0.1 pu`"),
            ("dw[k]", W, "speed deviation, `(omega - 1 pu) / 0.01 pu` (0 for a fuel cell)"),
            ("p[k]", W, "real power out of the terminal, pu on the DG's rating"),
            ("q[k]", W, "reactive power out of the terminal, pu on the DG's rating"),
            ("connected", 1, "1 while the breaker is closed"),
            ("setting[j]", K, "one-hot of the setting in force (continuous mode: the `P` parameters in force, "
                              "scaled to [-1, 1])")]
    if version == 1:
        rows += [("fuel", 1, "the power reference in force, -1 at the floor, +1 at the pre-fault value"),
                 ("vref", 1, "the voltage-reference offset in force, -1 at +0, +1 at +0.15 pu")]
    rows.append(("t_since", 1, "time since the first disturbance began / horizon (0 before it)"))
    out = ["| Num | Observation | Count | Value |", "|-----|-------------|-------|-------|"]
    k = 0
    for name, n, value in rows:
        num = f"{k}" if n == 1 else f"{k}-{k + n - 1}"
        out.append(f"| {num} | `{name}` | {n} | {value} |")
        k += n
    return "\n".join(out)


def _arguments(case: str, version: int) -> str:
    out = ["| Parameter | Type | Default | Unit | Envs | Description |",
           "|-----------|------|---------|------|------|-------------|"]
    for o in OPTIONS:
        if version not in o.versions:
            continue
        kinds = "all" if len(o.kinds) == 3 else ", ".join(o.kinds)
        default = o.default_for(version, case)
        out.append(f"| `{o.name}` | {o.type} | {default} | {o.unit or '-'} | {kinds} | {o.meaning} |")
    return "\n".join(out)


def _action_v0(case: str, s: dict) -> str:
    K = s["K"]
    cont = ", ".join(f"`{a}` `Box(-1, 1, ({n},))`" for a, n in s["continuous"].items())
    tie = case in CASE_BUS_TIE
    return f"""Discrete mode (default): `{s["action"]}` per agent (`K = {K}` settings):

- 0: keep the setting in force;
- 1..{K}: apply setting `k - 1` of the agent's table (1: setting 0, PSS off / slow gains; 2: the
  case's own controller; 3-{K}: the illustrative designs of `dgenv.envs.settings`);
- {K + 1}: disconnect the DG (open its breaker);
- {K + 2}: reconnect (only with `allow_reconnect=True`: the space grows by one);
- last: isolate ({"only with `isolate=True`: disconnect the DG and open the bus-tie in the same instant"
                 if tie else "not on this case, which has no bus-tie"}).

Masks: `infos[agent]["action_mask"]` (int8, one entry per action); a masked action is ignored
(treated as keep) and flagged `infos[agent]["invalid_action"]`. Continuous mode: {cont}: the
controller parameters scaled within `continuous_bounds`, then the breaker channel (> 0.5 open,
< -0.5 close). The centralised Gymnasium view acts with `{s["joint_action"]}`."""


def _action_v1(case: str, s: dict) -> str:
    K, tie = s["K"], case in CASE_BUS_TIE
    cont = ", ".join(f"`{a}` `Box(-1, 1, ({n},))`" for a, n in s["continuous"].items())
    fuel = " / ".join(f"{round(100 * f)} %" for f in FUEL_LEVELS[1:-1])
    vref = ", ".join(f"+{v:g}" for v in VREF_OFFSETS)
    breaker = ("0 keep, 1 disconnect, 2 reconnect (IEEE 1547-2018 Table 5 synchro-check), 3 isolate: disconnect the "
               "generator and open the bus-tie (on by default in discrete mode)" if tie else
               "0 keep, 1 disconnect, 2 reconnect (IEEE 1547-2018 Table 5 synchro-check); no isolate (no bus-tie)")
    return f"""Discrete mode (default): `{s["action"]}` per agent, the components `[pss, fuel, vref, breaker]`:

- `pss`: 0 keep, `k` = 1..{K} apply setting `k - 1`; `K = {K}`: {TASKS[case].pss_v1};
- `fuel`: 0 hold, 1 the pre-fault power reference, 2-{N_FUEL - 2} run back to {fuel} of it,
  {N_FUEL - 1} the floor; the reference moves at most at the turbine's rate (`dgenv.envs.levers`);
- `vref`: 0 hold, 1-{N_VREF - 1} the voltage reference at {vref} pu over the case's;
- `breaker`: {breaker}.

Masks: `infos[agent]["action_mask"]` is a tuple of four int8 arrays (one per component, as
`MultiDiscrete.sample(mask=...)` takes them); `infos[agent]["action_mask_flat"]` their
concatenation. Continuous mode: {cont}: the PSS (`Ks, gamma, sigma`) or fuel-cell PI parameters
scaled within their bounds, the fuel target (-1 floor, +1 pre-fault), the voltage offset (-1: +0,
+1: +0.15 pu), the breaker channel (> 0.5 open, < -0.5 close). The centralised Gymnasium view
acts with `{s["joint_action"]}`."""


_REWARD_V0 = """Per agent and control interval `[t, t + T]` (`dgenv.envs.reward`; horizon `H`):

```
r_i = - w_speed * (J_LCA,i(t+T) - J_LCA,i(t))     while its DG is connected
      - w_disconnect                              in the interval it disconnects
      - w_offline * (H - t - T)                   in that interval too, if the disconnection is final
      - w_offline * T                             per interval disconnected (allow_reconnect only)
      - w_voltage * (s outside the IEEE 1547-2018 Category II ride-through envelope)
      - w_instability                             when the episode fails, if connected during the
                                                  interval (failure_shared=True: every agent)
```

`J_LCA,i = integral (omega_i - 1)^2 dt` (dissertation eq. 4.7, pu^2 s). Weights: `w_speed`
{w_speed}, `w_disconnect` {w_disconnect}, `w_offline` {w_offline} /s, `w_voltage` {w_voltage} /s,
`w_instability` {w_instability}."""

_REWARD_V1 = """Minus the increment of the episode cost of `dgenv.envs.cost` over the interval /
`reward_scale` ({reward_scale} kWh per unit by default): each agent pays its own DG's lost
generation (to the horizon, refunded on reconnection), the increment of its J term
`min(w_j J_LCA, w_gen P0 H)` and its ride-through trip charge, plus the team's load not served
and a failure's losses (every DG still connected and the blackout's load, to the horizon)
(`dgenv.envs.cost_reward`). Summed over the agents, the episode's rewards are minus the episode
cost; `infos[agent]` carries `cost_terms`, `own_cost` and `team_cost` (kWh-equivalent)."""


def _episode_end(case: str, version: int) -> str:
    d = {o.name: o.default_for(version, case) for o in OPTIONS if version in o.versions}
    n = round(DEFAULTS["horizon"] / DEFAULTS["control_interval"])
    failures = (f"1. Termination (every agent): loss of synchronism (two connected machines of an island, or a "
                f"machine and the infinite bus, more than `los_deg` = {d['los_deg']} degrees apart);\n"
                f"2. Termination: voltage collapse (a connected DG below `v_collapse` = {d['v_collapse']} pu for "
                f"`t_collapse` = {d['t_collapse']} s);\n"
                f"3. Termination: frequency out of `f_limits_hz` = {d['f_limits_hz']} Hz for more than `t_freq` = "
                f"{d['t_freq']} s;\n"
                "4. Termination: divergence (the engine stopped the scenario);\n")
    if version == 0:
        own = ("5. Termination (one agent): its DG disconnected, without `allow_reconnect` (with "
               "`agent_death=False` it stays in `env.agents`, masked to keep); when no DG is left connected the "
               "episode ends" + ("; on this ship, without an infinite bus, the last DG's disconnection is a "
                                 "blackout, a voltage collapse" if case == "aens" else "") + ";\n")
    else:
        own = ("5. Agents stay in the episode after tripping (`agent_death` and `allow_reconnect` defaults); "
               "\"all DGs disconnected\" does not end a v1 episode while reconnection is on;\n")
    return failures + own + (f"6. Truncation: the horizon, `horizon` = {d['horizon']} s ({n} control intervals of "
                             f"{d['control_interval']} s; or `max_cycles`).")


_HISTORY = """- v0: one action per agent and interval: a stabiliser setting from an illustrative table
  (the three-parameter PSS form of dissertation section 4.3.2) or a breaker action
  (`Discrete(K + 2)`); reward of `dgenv.envs.reward` (J_LCA of eq. 4.7, offline time, the
  ride-through envelope, instability penalties); reconnection and the cooperative failure rule
  opt-in.
- v1: per agent, at once, a PSS setting from the shipped GPSO databases (dissertation section 4.4
  and Appendix E), a fuel runback at the turbine's rate (Fig. 4.1, section 4.2.2; Fig. 3.2,
  Table C.1), an exciter reference offset and a breaker action (`MultiDiscrete([K + 1, 6, 5, B])`,
  per-component masks); reconnection through the IEEE 1547-2018 Table 5 synchro-check on
  (`allow_reconnect=True`); the ship's isolate action on (section 5.4.1); reward minus the episode
  cost's increment (`dgenv.envs.cost`) with the own/team split (`reward_scale` replaces the v0
  weights and `failure_shared`); agents stay after tripping (`agent_death=False`). The physics,
  scenarios, the v0 observation channels and the episode ends are unchanged; v0 stays supported
  (the same episodes bit for bit)."""


def task_doc(case: str, version: int) -> str:
    """The docstring of the task module of ``case`` in ``version`` (module docstring)."""
    info = (ENVS if version == 0 else ENVS_V1)[case]
    facts, s = TASKS[case], spaces_of(case, version)
    agents = ", ".join(f"`{a}`" for a in s["agents"])
    scn = ", ".join(f"`{x.id.split('/')[-1]}`" for x in default_scenarios(case))
    obs_c = ", ".join(f"`{a}` {n}" for a, n in s["obs_continuous"].items())
    weights = {o.name: o.default_for(0, case) for o in OPTIONS if o.name.startswith("w_")}
    v0_only = "; the v0 reward weights and `failure_shared` raise `TypeError`" if version else ""
    if version == 0:
        what = ("One local control agent per DG (dissertation sections 3.5 and 4.4) acts, every control "
                "interval, on its own stabiliser setting or its breaker, and observes only its own terminals.")
        reward = _REWARD_V0.format(**weights)
        extra_obs = ""
    else:
        what = ("Every DG agent sets, each control interval and all at once, its stabiliser, its prime "
                "mover's power reference (a fuel runback), its exciter's voltage reference (field forcing) and "
                "its breaker; the reward is the episode cost.")
        reward = _REWARD_V1.format(reward_scale=next(o for o in OPTIONS if o.name == "reward_scale")
                                   .default_for(1, case).strip("`"))
        extra_obs = ", the v0 channels with `fuel` and `vref` before `t_since`"
    body = {
        "Description": f"""{what} Agents: {agents}; {facts.dgs}. The case `{case}` is that of
dissertation {facts.where} (`docs/environments.md`, `docs/cases.md`).

`parallel_env(**kwargs)` returns the `ParallelEnv`, `env(**kwargs)` its AEC form (PettingZoo's
`parallel_to_aec` and `OrderEnforcingWrapper`); the centralised Gymnasium view is
`gym.make("{info.gym_id}")`, the batched one `gym.make_vec("{info.gym_id}", num_envs=N,
vectorization_mode="vector_entry_point")`.

```python
from dgenv.envs import {info.name}
env = {info.name}.parallel_env()
obs, infos = env.reset(seed=0)
```""",
        "Action Space": (_action_v0 if version == 0 else _action_v1)(case, s),
        "Observation Space": f"""Per agent `Box(-10, 10, ({s["obs"]},), float32)` with the default options
(`W = obs_window` = {s["W"]} samples `obs_sample_period` apart, oldest first{extra_obs}; `env.observation_channels(agent)`
names them):

{_channels(s, version)}

Continuous mode: `setting` holds the `P` scaled parameters (observation sizes {obs_c}).
`emergency_obs=True` appends the other agents' LES and the GES. The global state (`env.state()`, the centralised
view's observation) has {s["state"]} channels ({s["state_continuous"]} in continuous mode): every
agent's local observation, the LES of every agent, the GES, the agents' rotor angles, the largest
in-island separation and the episode time.""",  # noqa: E501 - the documentation's lines as written
        "Rewards": reward,
        "Starting State": f"""The scenario's initialised operating point with every DG connected, setting
`initial_setting` (1: the case's own controller){", the references at their pre-fault values" if version else ""};
the scenario drawn uniformly from `scenarios` by `reset(seed=...)` (or given by
`reset(options={{"scenario": ...}})`). The default list: bolted three-phase faults {scn}
(`<a>-<b>-<ms>ms-<mode>`: at the `a` end of line `a-b`, cleared by opening the line or keeping it).""",
        "Episode End": _episode_end(case, version),
        "Arguments": f"""The keyword options of version {version} (`dgenv.envs.options.OPTIONS`; a misspelt one raises
`TypeError` naming it, a bad value `ValueError` naming the field{v0_only}):

{_arguments(case, version)}""",
        "Version History": _HISTORY,
    }
    head = f"PettingZoo environment `{info.name}` (task v{version}): {info.title}.\n\n"
    return head + "\n\n".join(f"## {name}\n\n{body[name]}" for name in SECTIONS) + "\n"


__all__ = ["SECTIONS", "TASKS", "TaskFacts", "settings_count", "spaces_of", "task_doc"]
