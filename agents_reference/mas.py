"""The dissertation's multi-agent system as a policy in the PettingZoo environments.

:class:`MASPolicy` holds one :class:`~agents_reference.local_agent.LocalControlAgent` per DG
and the :class:`~agents_reference.global_agent.GlobalControlAgent`. ``policy(obs, infos)``
maps the parallel environment's observations to actions, each LCA seeing only its own
observation; :meth:`MASPolicy.end_episode` hands the LCAs' reports and the LES flags to the GCA,
which learns between episodes (GPSO designs, and the classifier retraining of its trainer).
:func:`mas_env` builds the environment the agents need (continuous actions; every
terminal-voltage sample at the simulator's step in the observation; the LES/GES channels on).

Table 4.8's "agent lacks a stored controller" is the scenario's ``missing_controllers``: for
that episode those DGs read the database without their own entries (:class:`DatabaseView`).
The shipped database of each case is named by its profile (:data:`dgenv.cases.profiles.PROFILES`).
"""

from __future__ import annotations

from dgenv.baselines.controller_db import ControllerDB
from dgenv.cases.profiles import PROFILES
from dgenv.envs.observation import W_SCALE

from .global_agent import GlobalControlAgent
from .local_agent import DISCONNECTED, LCAConfig, LocalControlAgent

#: case -> shipped controller database file (``dgenv/data``): the case profiles' ``controller_db``
SHIPPED_DB = {case: p.controller_db for case, p in PROFILES.items() if p.controller_db}


class DatabaseView:
    """The local database as DG ``gen`` sees it, with the entries of ``hidden`` DGs removed."""

    def __init__(self, db: ControllerDB, hidden=()):
        self.db, self.hidden = db, set(hidden)

    def lookup(self, gen, line, code):
        return None if gen in self.hidden else self.db.lookup(gen, line, code)


def shipped_database(case: str) -> ControllerDB:
    """The controller database shipped for ``case`` (``dgenv/data``)."""
    from dgenv.baselines.classifier import DATA_DIR

    if case not in SHIPPED_DB:
        raise ValueError(f"case: no shipped controller database for {case!r} (have {sorted(SHIPPED_DB)})")
    return ControllerDB.load(DATA_DIR / SHIPPED_DB[case], case=case)


def mas_env(case: str, scenarios=None, **options):
    """The parallel environment of ``case`` set up for the reference agents."""
    from dgenv.envs import make_parallel
    from dgenv.scenarios import system_for
    from dgenv.sim.engine import Simulator

    dt = options.pop("dt", None) or Simulator(system_for(case), record="none").dt
    interval = options.pop("control_interval", 0.02)
    n = int(round(interval / dt))
    return make_parallel(case, scenarios=scenarios, action_mode="continuous", obs_window=n, obs_sample_period=dt,
                         dt=dt, control_interval=interval, emergency_obs=True, **options)


class MASPolicy:
    """Local agents plus the global agent; call :meth:`reset` at every episode start.

    ``gca``: the global agent (None: nothing is learned between episodes). ``trainer``: a
    :class:`~agents_reference.retraining.ClassifierTrainer`, handed to the global agent, which
    owns the retraining (``GlobalControlAgent(trainer=...)``); without a ``gca`` the policy
    builds one that only retrains (``designs=False``). ``restore_delay``: s without a violation
    before the restoration request.
    """

    def __init__(self, env, database: ControllerDB, classifiers: dict, *, config: LCAConfig = LCAConfig(),
                 gca: GlobalControlAgent = None, trainer=None, restore_delay: float = 1.0):
        self.env, self.db, self.cfg = env, database, config
        self.case = env.unwrapped.cfg.case
        self.classifiers = classifiers
        if trainer is not None:
            if gca is None:
                gca = GlobalControlAgent(self.case, database, trainer=trainer, designs=False)
            elif gca.trainer is None:
                gca.trainer = trainer
            elif gca.trainer is not trainer:
                raise ValueError("trainer: the global agent already has another ClassifierTrainer")
        self.gca = gca
        if not (isinstance(restore_delay, (int, float)) and restore_delay >= 0):
            raise ValueError(f"restore_delay: must be a number of seconds >= 0, got {restore_delay!r}")
        self.restore_delay = float(restore_delay)
        self.lcas = {}
        self.scenario = None
        self._calm_since = None

    @property
    def trainer(self):
        """The global agent's :class:`~agents_reference.retraining.ClassifierTrainer` (or None)."""
        return self.gca.trainer if self.gca is not None else None

    def _bounds(self, agent):
        return self.env.unwrapped.cfg.bounds["IEEEST"]

    def reset(self, scenario) -> None:
        cfg = self.env.unwrapped.cfg
        self._calm_since = None
        view = DatabaseView(self.db, scenario.missing_controllers)
        self.scenario = scenario
        self.lcas = {a: LocalControlAgent(a, view, self.classifiers[a], self._bounds(a), cfg.obs_window,
                                          cfg.obs_sample_period, self.cfg) for a in self.env.possible_agents}

    def __call__(self, obs: dict, infos: dict) -> dict:
        out = {a: self.lcas[a].act(obs[a], float(infos[a]["t"])) for a in obs}
        self._restoration(obs, infos)
        return out

    def _restoration(self, obs, infos) -> None:
        """The global agent's restoration request (section 3.5.3: "it will initiate a request to
        restore the disconnected DGs"): sent to every disconnected agent once no connected agent
        has seen a violation for ``restore_delay`` seconds; only where the environment allows
        reconnection."""
        if not self.env.unwrapped.cfg.allow_reconnect or not obs:
            return
        t = max(float(infos[a]["t"]) for a in obs)
        off = [a for a in obs if self.lcas[a].state == DISCONNECTED]
        busy = any(self.lcas[a].state != DISCONNECTED and self.lcas[a].bad_since is not None for a in obs)
        if not off or busy:
            self._calm_since = None
            return
        self._calm_since = t if self._calm_since is None else self._calm_since
        if t - self._calm_since >= self.restore_delay - 1e-9:
            for a in off:
                self.lcas[a].request_restore(t)

    def end_episode(self, infos: dict) -> dict:
        reports = {a: lca.report() for a, lca in self.lcas.items()}
        les = {a: bool(infos.get(a, {}).get("les", False)) for a in self.lcas}
        done = self.gca.end_episode(self.scenario, reports, les) if self.gca is not None \
            else {"learned": None, "retrained": None}
        return {"reports": reports, "les": les, **done}


def run_episode(env, policy: MASPolicy, scenario, seed: int = 0) -> dict:
    """One episode of ``scenario`` (a Scenario of the env's list) under ``policy``: J_LCA and
    verdict per agent, the local agents' reports, the LES flags, what the GCA learned, and the
    speed deviation (pu) each agent saw at the end of every control interval."""
    obs, infos = env.reset(seed=seed, options={"scenario": scenario})
    policy.reset(infos[env.possible_agents[0]]["scenario"])
    last = dict(infos)
    w = env.unwrapped.cfg.obs_window
    t, dw = [0.0], [[0.0] * len(env.possible_agents)]
    while env.agents:
        obs, rewards, term, trunc, infos = env.step(policy(obs, infos))
        last.update(infos)
        t.append(float(last[env.possible_agents[0]]["t"]))
        dw.append([float(obs[a][2 * w - 1]) * W_SCALE if a in obs else float("nan") for a in env.possible_agents])
    out = policy.end_episode(last)
    out["t"], out["speed_dev"] = t, dw
    out["j_lca"] = {a: float(last[a]["j_lca"]) for a in env.possible_agents}
    out["verdict"] = {a: last[a]["verdict"] for a in env.possible_agents}
    ended = [v for v in out["verdict"].values() if v != "running"]
    out["episode_verdict"] = ended[0] if ended else "running"
    out["scenario"] = last[env.possible_agents[0]]["scenario"].id
    return out


__all__ = ["DatabaseView", "MASPolicy", "mas_env", "run_episode", "shipped_database"]
