"""Batched episode core shared by the PettingZoo, Gymnasium and vector environments.

:class:`EpisodeCore` runs ``N`` episode slots of one case. A scenario's load, dispatch and
substation strength define its operating point, an initialised system of its own; the core
holds one :class:`~dgenv.sim.engine.Simulator` of batch ``N`` per integration step in use (in
practice one), with every operating point met registered in it (``Simulator.add_point``), so
each control interval costs one compiled call whatever the mix of operating points. Slot ``b``
is scenario ``b`` of that Simulator. Episodes that start while others run begin at the
Simulator's present time: their disturbances are shifted by it.

Only RL interface code lives here: actions become controller parameter rows and breaker
events (``set_online``, ``resynchronise``), the engine integrates, and the records become
observations, rewards and episode ends. The physics stays in ``dgenv.sim``.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numba
import numpy as np

from ..sim import layout as L
from ..sim.engine import ST_OK, ST_PARKED, STEP_CANDIDATES, Simulator, choose_step, initial_outputs
from ..sim.models import by_group
from . import core_kernels as kernels
from .defaults import CASE_BUS_TIE
from .observation import ObservationSpec
from .options import DEFAULTS
from .reward import RewardWeights, default_weights, envelope
from .settings import CONTINUOUS_BOUNDS, SOFC_GAINS, agent_controllers, default_settings, load_settings

ACTION_MODES = ("discrete", "continuous")
VERDICT_RUNNING, VERDICT_STABLE = "running", "stable"
VERDICT_LOS, VERDICT_COLLAPSE, VERDICT_DIVERGED = "loss of synchronism", "voltage collapse", "diverged"
VERDICT_ALL_OFF, VERDICT_FREQ = "all DGs disconnected", "frequency out of range"
BREAKER_OPEN, BREAKER_CLOSE = 0.5, -0.5     # continuous breaker channel thresholds
SYNC_DF_HZ, SYNC_DV_PU, SYNC_DPHI_DEG = 0.3, 0.10, 20.0   # IEEE 1547-2018 Table 5, 0-500 kVA


def _number(name, value, low=None, high=None, integer=False, strict_low=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    if integer and int(value) != value:
        raise ValueError(f"{name}: must be an integer, got {value!r}")
    if low is not None and (value <= low if strict_low else value < low):
        raise ValueError(f"{name}: must be {'>' if strict_low else '>='} {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name}: must be <= {high}, got {value!r}")
    return int(value) if integer else float(value)


def _multiple(name, value, base, base_name):
    k = value / base
    if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
        raise ValueError(f"{name} ({value} s) must be a positive multiple of {base_name} ({base} s)")
    return int(round(k))


def resolve_scenarios(scenarios, case: str) -> tuple:
    """A tuple of :class:`~dgenv.scenarios.Scenario` for ``case`` from the ``scenarios`` argument.

    ``None``: the case's default list (:mod:`dgenv.envs.defaults`); a string: a named set of
    :mod:`dgenv.scenario_sets` (``get_set(name, case)``, loaded now); a Scenario, its dict, or an
    iterable of those.
    """
    from ..scenarios import Scenario
    from .defaults import default_scenarios

    if scenarios is None:
        out = default_scenarios(case)
    elif isinstance(scenarios, str):
        from ..scenarios import get_set

        out = tuple(get_set(scenarios, case))
    elif isinstance(scenarios, (Scenario, dict)):
        out = (scenarios,)
    else:
        try:
            out = tuple(scenarios)
        except TypeError:
            raise ValueError(f"scenarios: expected None, a set name, a Scenario or a list of them, "
                             f"got {type(scenarios).__name__}") from None
    res = []
    for k, s in enumerate(out):
        if isinstance(s, dict):
            s = Scenario.from_dict(s)
        if not isinstance(s, Scenario):
            raise ValueError(f"scenarios[{k}]: expected a Scenario or its dict, got {type(s).__name__}")
        if s.case != case:
            raise ValueError(f"scenarios[{k}] ({s.id}): its case is {s.case!r}, this environment runs {case!r}")
        res.append(s)
    if not res:
        raise ValueError("scenarios: the list is empty")
    return tuple(res)


@dataclass
class EnvConfig:
    """Validated options of an environment (the keyword arguments of every constructor).

    One field per option of :data:`dgenv.envs.options.OPTIONS` that the episode core reads (the
    table gives each one's type, default, unit and meaning; the defaults here are read from it),
    plus ``case``, the resolved ``scenarios``, the reward ``weights`` (None: the case's
    :func:`~dgenv.envs.reward.default_weights`) and ``record_buses`` (set when rendering).
    ``__post_init__`` checks every value; an error names the field and the value.
    """

    case: str
    scenarios: tuple
    action_mode: str = DEFAULTS["action_mode"]
    settings: object = DEFAULTS["settings"]
    initial_setting: int = DEFAULTS["initial_setting"]
    continuous_bounds: dict = DEFAULTS["continuous_bounds"]
    control_interval: float = DEFAULTS["control_interval"]
    horizon: float = DEFAULTS["horizon"]
    obs_window: int = DEFAULTS["obs_window"]
    obs_sample_period: float = DEFAULTS["obs_sample_period"]
    emergency_obs: bool = DEFAULTS["emergency_obs"]
    allow_reconnect: bool = DEFAULTS["allow_reconnect"]
    allow_disconnect: bool = DEFAULTS["allow_disconnect"]
    isolate: bool = DEFAULTS["isolate"]
    reconnect_delay: float = DEFAULTS["reconnect_delay"]
    weights: RewardWeights = None
    v_collapse: float = DEFAULTS["v_collapse"]
    t_collapse: float = DEFAULTS["t_collapse"]
    los_deg: float = DEFAULTS["los_deg"]
    f_limits_hz: tuple = DEFAULTS["f_limits_hz"]
    t_freq: float = DEFAULTS["t_freq"]
    agent_death: bool = DEFAULTS["agent_death"]
    failure_shared: bool = DEFAULTS["failure_shared"]
    dt: float = DEFAULTS["dt"]
    num_threads: int = DEFAULTS["num_threads"]
    record_buses: bool = False

    def __post_init__(self):
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode: must be one of {ACTION_MODES}, got {self.action_mode!r}")
        self.control_interval = _number("control_interval", self.control_interval, 0.0, 1.0, strict_low=True)
        self.horizon = _number("horizon", self.horizon, 0.0, strict_low=True)
        self.n_steps = _multiple("horizon", self.horizon, self.control_interval, "control_interval")
        self.obs_window = _number("obs_window", self.obs_window, 1, 1000, integer=True)
        if self.obs_sample_period is None:
            self.obs_sample_period = self.control_interval
        self.obs_sample_period = _number("obs_sample_period", self.obs_sample_period, 0.0, strict_low=True)
        self.samples_per_step = _multiple("control_interval", self.control_interval, self.obs_sample_period,
                                          "obs_sample_period")
        for name in ("emergency_obs", "allow_reconnect", "allow_disconnect", "isolate", "record_buses",
                     "agent_death", "failure_shared"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name}: must be True or False, got {getattr(self, name)!r}")
        if self.failure_shared and self.agent_death and self.allow_disconnect and not self.allow_reconnect:
            # a tripped agent has left the episode and can receive no later reward
            raise ValueError("failure_shared: True charges a failure to agents that have already disconnected, so "
                             "they must stay in the episode: needs agent_death=False (or allow_reconnect=True)")
        if self.isolate and (self.action_mode != "discrete" or not self.allow_disconnect):
            raise ValueError("isolate: the isolate action (disconnect and open the bus-tie) needs "
                             "action_mode='discrete' and allow_disconnect=True")
        self.reconnect_delay = _number("reconnect_delay", self.reconnect_delay, 0.0)
        self.v_collapse = _number("v_collapse", self.v_collapse, 0.0, 2.0)
        self.t_collapse = _number("t_collapse", self.t_collapse, 0.0, strict_low=True)
        self.los_deg = _number("los_deg", self.los_deg, 0.0, strict_low=True)
        if self.f_limits_hz is not None:
            lim = tuple(self.f_limits_hz)
            if len(lim) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in lim) \
                    or not 0 < lim[0] < lim[1]:
                raise ValueError(f"f_limits_hz: must be None or (low, high) Hz with 0 < low < high, got "
                                 f"{self.f_limits_hz!r}")
            self.f_limits_hz = (float(lim[0]), float(lim[1]))
        self.t_freq = _number("t_freq", self.t_freq, 0.0, strict_low=True)
        self.initial_setting = _number("initial_setting", self.initial_setting, 0, integer=True)
        self.num_threads = _number("num_threads", self.num_threads, 1, numba.config.NUMBA_NUM_THREADS, integer=True)
        if self.dt is not None:
            self.dt = _number("dt", self.dt, 0.0, 0.05, strict_low=True)
            _multiple("obs_sample_period", self.obs_sample_period, self.dt, "dt")
        if self.weights is None:
            self.weights = default_weights(self.case)
        bounds = dict(CONTINUOUS_BOUNDS)
        for model, rows in (self.continuous_bounds or {}).items():
            if model not in bounds:
                raise ValueError(f"continuous_bounds: unknown model {model!r} (models: {sorted(bounds)})")
            names = [r[0] for r in bounds[model]]
            rows = tuple(tuple(r) for r in rows)
            if [r[0] for r in rows] != names or any(len(r) != 3 or not (math.isfinite(r[1]) and math.isfinite(r[2])
                                                                        and r[1] < r[2]) for r in rows):
                raise ValueError(f"continuous_bounds[{model!r}]: need rows (name, low, high) with low < high "
                                 f"for {names}")
            bounds[model] = rows
        self.bounds = bounds


def _island_rows(system, cond):
    """``(lab, bus_lab, lab_inf)`` rows of one network condition, one entry per machine slot.

    ``lab``: island label (a bus index) of each connected synchronous machine, -1 for the
    others; ``bus_lab``: the label of every machine's bus; ``lab_inf``: whether that island
    holds the infinite bus.
    """
    labels = system.islands(cond.line_on)
    gen_on = np.array(cond.gen_on, dtype=bool)
    inf = set(labels[system.infinite_bus].tolist())
    bus_lab = labels[system.gen_bus].astype(np.int64)
    lab = np.full(system.ng, -1, dtype=np.int64)
    sync = np.asarray(system.sync_slots, dtype=int)
    on = sync[gen_on[sync]]
    lab[on] = bus_lab[on]
    lab_inf = np.array([int(v) in inf for v in bus_lab], dtype=bool)
    return lab, bus_lab, lab_inf


class _Pool:
    """The Simulator of one integration step (every operating point at that step, each added
    with ``add_point``) and the island rows of its network conditions."""

    def __init__(self, core, system, dt):
        cfg = core.cfg
        every = _multiple("obs_sample_period", cfg.obs_sample_period, dt, "dt")
        record = "all" if core.record_all else "gens"
        self.system = system                # point 0 (every point shares its buses, lines and machines)
        self.sim = Simulator(system, batch=core.n, dt=dt, record=record, record_every=every,
                             num_threads=cfg.num_threads)
        self.sim.park(None)
        self.active = np.zeros(core.n, dtype=bool)     # slots running in this Simulator
        self.points = {}                    # operating point key -> index in the Simulator
        ng = system.ng
        self.known = np.zeros(0, dtype=bool)
        self.lab = np.zeros((0, ng), dtype=np.int64)
        self.bus_lab = np.zeros((0, ng), dtype=np.int64)
        self.lab_inf = np.zeros((0, ng), dtype=bool)

    def point(self, op, system) -> int:
        """The Simulator's index of operating point ``op`` (``system``), added on first use."""
        k = self.points.get(op)
        if k is None:
            k = self.points[op] = 0 if not self.points and system is self.system else self.sim.add_point(system)
        return k

    def ensure(self, bs):
        """Make sure the island rows of the present condition of scenarios ``bs`` are known."""
        cur = self.sim._cur[bs]
        if cur.max() >= self.known.size or not self.known[cur].all():
            self._learn(cur, bs)

    def tables(self, bs):
        """Island rows (``_island_rows``) of the present condition of scenarios ``bs``:
        ``(lab, bus_lab, lab_inf)``, ``(len(bs), ng)`` each."""
        self.ensure(bs)
        cur = self.sim._cur[bs]
        return self.lab[cur], self.bus_lab[cur], self.lab_inf[cur]

    def _learn(self, cur, bs):
        top = int(cur.max()) + 1
        if top > self.known.size:
            grow = top - self.known.size
            ng = self.system.ng
            self.known = np.concatenate([self.known, np.zeros(grow, dtype=bool)])
            self.lab = np.concatenate([self.lab, np.full((grow, ng), -1, dtype=np.int64)])
            self.bus_lab = np.concatenate([self.bus_lab, np.zeros((grow, ng), dtype=np.int64)])
            self.lab_inf = np.concatenate([self.lab_inf, np.zeros((grow, ng), dtype=bool)])
        for i in np.flatnonzero(~self.known[cur]):
            pid = cur[i]
            if not self.known[pid]:
                self.lab[pid], self.bus_lab[pid], self.lab_inf[pid] = _island_rows(self.system,
                                                                                    self.sim._cond[int(bs[i])])
                self.known[pid] = True


class _SimEntry:
    """One operating point: its system, its index in the Simulator of its step (``pool``) and
    what the core keeps about it (initial outputs, the scenarios' event actions)."""

    def __init__(self, core, op, system):
        cfg = core.cfg
        self.k0_default = None         # whether the initial setting is the case's own (EpisodeCore)
        dt = cfg.dt
        if dt is None:
            h0 = choose_step(system)
            dt = next((h for h in STEP_CANDIDATES if h <= h0 + 1e-12 and
                       abs(cfg.obs_sample_period / h - round(cfg.obs_sample_period / h)) < 1e-9),
                      STEP_CANDIDATES[-1])
        pool = core.pools.get(dt)
        if pool is None:
            _multiple("obs_sample_period", cfg.obs_sample_period, dt, "dt")
            pool = core.pools[dt] = _Pool(core, system, dt)
        self.op, self.system, self.pool, self.sim = op, system, pool, pool.sim
        self.point = pool.point(op, system)
        vt, omega, pe, qe = initial_outputs(system)
        slots = core.machine_slots
        self.init = np.stack([vt[slots], omega[slots], pe[slots], qe[slots]])        # (4, A)
        self.events = {}                  # id(scenario) -> (scenario, its event actions on this system)

    @property
    def lab(self):
        return self.pool.lab

    @property
    def bus_lab(self):
        return self.pool.bus_lab

    @property
    def lab_inf(self):
        return self.pool.lab_inf

    def ensure(self, bs):
        self.pool.ensure(bs)

    def tables(self, bs):
        return self.pool.tables(bs)


@dataclass
class StepResult:
    """Arrays of one step over all ``N`` slots (rows of slots not stepped are zero / False)."""

    rewards: np.ndarray        # (N, A)
    terminated: np.ndarray     # (N, A) bool
    truncated: np.ndarray      # (N, A) bool
    invalid: np.ndarray        # (N, A) bool: a masked or impossible action was ignored
    outside: np.ndarray        # (N, A) s outside the ride-through envelope in the interval
    stepped: np.ndarray        # (N,) bool
    joint: np.ndarray = None   # (N,) the centralised reward where it is not the agents' sum (v1)


class EpisodeCore:
    """``n`` episode slots of the case of ``cfg`` (see the module docstring)."""

    def __init__(self, cfg: EnvConfig, n: int):
        self.cfg, self.n = cfg, int(n)
        sys0 = cfg.scenarios[0].system()
        self.system0 = sys0
        ctrl = agent_controllers(sys0)
        self.agents = list(ctrl)
        self.A = A = len(self.agents)
        self.machine_slots = np.array([ctrl[a][2] for a in self.agents], dtype=int)
        self.model = [ctrl[a][0] for a in self.agents]
        self.is_sofc = np.array([m == "SOFC" for m in self.model])
        case = sys0.case
        self.sn = np.array([case.find("SOFC" if m == "SOFC" else _machine_model(case, a), a)["Sn"] / case.mva
                            for a, m in zip(self.agents, self.model)])
        self.fn = sys0.mach[self.machine_slots, L.M_FN]
        self.table = default_settings(sys0) if cfg.settings is None else load_settings(cfg.settings, sys0)
        self.K = self.table.k
        if cfg.initial_setting >= self.K:
            raise ValueError(f"initial_setting: must be < the number of settings ({self.K}), got {cfg.initial_setting}")
        self.rows = [self.table.rows[a] for a in self.agents]
        # every agent a stabiliser: one (A, K, N_PSS) table, so a step writes all agents at once
        self._pss_table = np.stack(self.rows) if all(m == "IEEEST" for m in self.model) else None
        self.discrete = cfg.action_mode == "discrete"
        self.n_actions = self.K + 2 + (1 if cfg.allow_reconnect else 0)
        self.tie = CASE_BUS_TIE.get(cfg.case) if cfg.isolate else None
        if cfg.isolate:
            if self.tie is None or self.tie not in sys0.net.line_index:
                raise ValueError(f"isolate: case {cfg.case} has no bus-tie (cases with one: {sorted(CASE_BUS_TIE)})")
            self.iso_action = self.n_actions          # the last action
            self.n_actions += 1
        else:
            self.iso_action = -1
        self.P = np.array([len(cfg.bounds[m]) for m in self.model])
        self.Pmax = int(self.P.max())
        self.lo = np.zeros((A, self.Pmax))
        self.hi = np.ones((A, self.Pmax))
        for i, m in enumerate(self.model):
            for j, (_, lo, hi) in enumerate(cfg.bounds[m]):
                self.lo[i, j], self.hi[i, j] = lo, hi
        sizes = {a: (self.K if self.discrete else int(self.P[i])) for i, a in enumerate(self.agents)}
        self.spec = ObservationSpec(self.agents, sizes, cfg.obs_window, cfg.emergency_obs)
        self.sizes_p = np.array([sizes[a] for a in self.agents], dtype=np.int64)
        self.has_inf = len(sys0.infinite_bus) > 0
        speed = (0.0, 0.0, 0.0) if cfg.f_limits_hz is None else \
            (cfg.f_limits_hz[0] / case.freq, cfg.f_limits_hz[1] / case.freq, cfg.t_freq)
        w = cfg.weights
        f = float
        self._settings = kernels.StepSettings(
            f(cfg.obs_sample_period), f(cfg.v_collapse), f(cfg.t_collapse), f(cfg.los_deg), f(cfg.n_steps),
            f(w.w_speed), f(w.w_disconnect), f(w.w_offline), f(w.w_voltage), f(w.w_instability),
            bool(cfg.allow_reconnect), f(cfg.control_interval), bool(self.has_inf), f(speed[0]), f(speed[1]),
            f(speed[2]), bool(cfg.agent_death), bool(cfg.failure_shared))
        self.sims = OrderedDict()          # operating point key -> _SimEntry
        self.pools = {}                    # integration step -> _Pool (its Simulator)
        self._alloc()

    # ---------------- state ----------------
    def _alloc(self):
        n, A, W = self.n, self.A, self.cfg.obs_window
        self.entry = [None] * n
        self._entry_code = np.full(n, -1, dtype=np.int64)   # index of self.entry[b] in self.sims
        self.scenario = np.full(n, None, dtype=object)
        self.t_dist = np.full(n, np.inf)
        self.steps = np.zeros(n, dtype=np.int64)
        self.done = np.ones(n, dtype=bool)
        self.alive = np.zeros((n, A), dtype=bool)
        self.connected = np.zeros((n, A), dtype=bool)
        self.les = np.zeros((n, A), dtype=bool)
        self.tie_open = np.zeros(n, dtype=bool)        # the bus-tie opened by an isolate action
        self.isolating = np.zeros((n, A), dtype=bool)  # isolate actions taken this step
        self.setting = np.zeros((n, A), dtype=np.int64)
        self.params = np.zeros((n, A, self.Pmax))
        self.off_since = np.zeros((n, A))
        self.j_prev = np.zeros((n, A))
        self.j_lca = np.zeros((n, A))
        self.collapse_t = np.zeros((n, A))
        self.freq_t = np.zeros((n, A))
        nu, no = _ENVELOPE[0].size, _ENVELOPE[2].size
        self.under = np.zeros((n, A, nu))
        self.over = np.zeros((n, A, no))
        smax = max(self.spec.size.values())
        self._obs_e = np.zeros((n, A, smax))
        self._obs_l = np.zeros((n, A, max(self.spec.base_size.values())))
        self._state = np.zeros((n, self.spec.state_size))
        self.win = np.zeros((n, A, 4, W))
        self.angle = np.zeros((n, A))
        self.sep_deg = np.zeros(n)
        self.status_text = [""] * n
        self.verdict = np.full(n, VERDICT_RUNNING, dtype=object)
        self.mask = np.zeros((n, A, self.n_actions), dtype=np.int8)
        self.record_all = self.cfg.record_buses or self.cfg.allow_reconnect
        if self.record_all:
            self.vbus = np.zeros((n, self.system0.net.nb), dtype=complex)
            self.omega_all = np.ones((n, self.system0.ng))

    def _entry_for(self, scenario) -> _SimEntry:
        op = scenario.operating_point
        e = self.sims.get(op)
        if e is None:
            system = scenario.system()
            if system.gen_ids != self.system0.gen_ids:
                raise ValueError(f"scenario {scenario.id}: its operating point changes the machines of the case")
            e = self.sims[op] = _SimEntry(self, op, system)
            e.code = len(self.sims) - 1
        return e

    def release(self) -> None:
        """Drop the Simulators (``close``): the next episode builds them again."""
        self.sims.clear()
        self.pools.clear()
        self.entry = [None] * self.n
        self._entry_code[:] = -1

    def reset_slots(self, slots, scenarios) -> None:
        """Start a new episode of ``scenarios[i]`` in slot ``slots[i]``."""
        slots = [int(b) for b in slots]
        cfg = self.cfg
        by_entry, by_pool = {}, {}
        for b, scn in zip(slots, scenarios):
            e = self._entry_for(scn)
            old = self.entry[b]
            if old is not None and old.pool is not e.pool and old.pool.active[b]:
                old.sim.park([b])
                old.pool.active[b] = False
            self.entry[b] = e
            self._entry_code[b] = e.code
            self.scenario[b] = scn
            by_entry.setdefault(id(e), (e, []))[1].append(b)
            group = by_pool.setdefault(id(e.pool), (e.pool, [], []))
            group[1].append(b)
            group[2].append(e.point)
        for pool, bs, pts in by_pool.values():
            others = pool.active.copy()
            others[bs] = False
            if not others.any():            # nothing else runs: the whole batch starts at t = 0
                point = pool.sim.point
                point[bs] = pts
                pool.sim.reset(None, point=point)
                idle = np.flatnonzero(~np.isin(np.arange(self.n), bs))
                if idle.size:
                    pool.sim.park(idle)
            else:
                pool.sim.reset(bs, point=np.array(pts, dtype=np.int64))
            pool.active[bs] = True
        for e, bs in by_entry.values():
            t0 = e.sim.t
            same = {}
            for b in bs:
                scn = self.scenario[b]
                same.setdefault(id(scn), (scn, []))[1].append(b)
                self.t_dist[b] = scn.t_disturbance if scn.t_disturbance is not None else np.inf
            for scn, group in same.values():
                known = e.events.get(id(scn))
                if known is None or known[0] is not scn:
                    known = e.events[id(scn)] = (scn, sorted(((float(t), a) for ev in scn.sim_events(e.system.net)
                                                              for t, a in ev.actions()), key=lambda ta: ta[0]))
                if known[1]:
                    e.sim.add_actions(known[1], scenarios=group, t0=t0)
            idx = np.array(bs)
            self.win[idx] = e.init[None, :, :, None].transpose(0, 2, 1, 3)
        idx = np.array(slots, dtype=np.int64)
        k0 = cfg.initial_setting
        self.tie_open[idx] = False
        kernels.reset_rows(idx, k0, self.steps, self.done, self.alive, self.connected, self.les, self.setting,
                           self.off_since, self.j_prev, self.j_lca, self.collapse_t, self.freq_t, self.under,
                           self.over, self.angle, self.sep_deg)
        for b in slots:
            self.verdict[b] = VERDICT_RUNNING
            self.status_text[b] = "ok"
        for e, bs in by_entry.values():
            bs = np.array(bs)
            if self.discrete:
                if not self._initial_is_default(e):     # reset already put the case's settings back
                    self._write_settings(e.sim, bs, np.full((len(bs), self.A), k0))
            else:
                self.params[bs] = self._params_in_force(e.sim, bs)
        if self.record_all:
            for e, bs in by_entry.values():
                self.vbus[bs] = e.system.pf.v
                self.omega_all[bs] = 1.0
        self._update_masks(idx)

    # ---------------- actions ----------------
    def _initial_is_default(self, e) -> bool:
        """Whether the initial setting equals the case's own stabiliser rows of entry ``e``."""
        if e.k0_default is None:
            e.k0_default = self._pss_table is not None and bool(np.array_equal(
                self._pss_table[:, self.cfg.initial_setting], e.system.pss[self.machine_slots]))
        return e.k0_default

    def _write_settings(self, sim, bs, k):
        """Write setting ``k[i, a]`` (>= 0) of agent ``a`` into scenario ``bs[i]`` of ``sim``."""
        if self._pss_table is not None:
            kernels.write_pss_settings(sim.pss, np.asarray(bs, dtype=np.int64), self.machine_slots, self._pss_table,
                                       np.asarray(k, dtype=np.int64))
            return
        for a in range(self.A):
            sel = k[:, a] >= 0
            if not sel.any():
                continue
            g = self.machine_slots[a]
            rows = self.rows[a][k[sel, a]]
            if self.model[a] == "IEEEST":
                sim.pss[bs[sel], g, :] = rows
            else:
                sim.mach[bs[sel][:, None], g, _SOFC_COLS] = rows

    def _write_params(self, sim, bs, x):
        """Write the scaled parameters ``x`` (``(n, A, Pmax)`` in [-1, 1]) into scenarios ``bs`` of ``sim``."""
        val = self.lo + 0.5 * (x + 1.0) * (self.hi - self.lo)
        for a in range(self.A):
            g = self.machine_slots[a]
            v = val[:, a]
            if self.model[a] == "IEEEST":
                ks, gamma, sigma = v[:, 0], v[:, 1], v[:, 2]
                t2 = 1.0 / (sigma * np.sqrt(gamma))
                t1 = gamma * t2
                sim.pss[bs[:, None], g, _PSS3_COLS] = np.stack([t1, t2, t1, t2, ks, np.ones_like(ks)], axis=1)
            else:
                sim.mach[bs[:, None], g, _SOFC_COLS] = v[:, :4]

    def _params_in_force(self, sim, bs):
        """The controller parameters in force, scaled to [-1, 1] (``(n, A, Pmax)``)."""
        out = np.zeros((len(bs), self.A, self.Pmax))
        for a in range(self.A):
            g = self.machine_slots[a]
            if self.model[a] == "IEEEST":
                p = sim.pss[bs, g]
                t1, t2 = p[:, _IEEEST["T1"]], p[:, _IEEEST["T2"]]
                with np.errstate(divide="ignore", invalid="ignore"):
                    gamma = np.where(t2 > 0, t1 / t2, 1.0)
                    sigma = np.where(t1 * t2 > 0, 1.0 / np.sqrt(t1 * t2), self.hi[a, 2])
                v = np.stack([p[:, _IEEEST["KS"]] * p[:, _IEEEST["u"]], gamma, sigma], axis=1)
            else:
                v = sim.mach[bs, g][:, _SOFC_COLS]
            k = v.shape[1]
            out[:, a, :k] = np.clip(2.0 * (v - self.lo[a, :k]) / (self.hi[a, :k] - self.lo[a, :k]) - 1.0, -1.0, 1.0)
        return out

    def _sync_ok(self, e, b: int, a: int) -> bool:
        """Whether agent ``a`` of slot ``b`` (disconnected) may close its breaker now."""
        t = self.steps[b] * self.cfg.control_interval
        if t - self.off_since[b, a] < self.cfg.reconnect_delay - 1e-9:
            return False
        if e.sim.status[b] != ST_OK:
            return False
        if self.is_sofc[a]:
            return True
        from ..sim.models import genrou

        g = int(self.machine_slots[a])
        lab, bus_lab, lab_inf = (x[0] for x in e.tables(np.array([b])))
        members = np.flatnonzero(lab == bus_lab[g])
        has_inf = bool(lab_inf[g])
        if not has_inf and members.size == 0:
            return False
        w_ref = 1.0 if has_inf else float(np.mean(self.omega_all[b, members]))
        emf, _ = genrou.internal_emf(e.sim.x[b], g, e.sim.mach[b])
        vb = self.vbus[b, int(e.system.gen_bus[g])]
        dphi = abs((np.angle(emf) - np.angle(vb) + np.pi) % (2 * np.pi) - np.pi)
        return (abs(self.win[b, a, 1, -1] - w_ref) * self.fn[a] <= SYNC_DF_HZ
                and abs(abs(emf) - abs(vb)) <= SYNC_DV_PU and math.degrees(dphi) <= SYNC_DPHI_DEG)

    def _update_masks(self, idx):
        kernels.base_masks(idx, self.alive, self.connected, self.K, self.cfg.allow_reconnect, self.mask)
        if not self.cfg.allow_disconnect:
            self.mask[idx, :, self.K + 1] = 0
        if self.iso_action >= 0:
            self.mask[idx, :, self.iso_action] = self.mask[idx, :, self.K + 1] * ~self.tie_open[idx][:, None]
        if self.cfg.allow_reconnect:
            K = self.K
            for b in idx:
                for a in np.flatnonzero(self.alive[b] & ~self.connected[b]):
                    self.mask[b, a, K + 2] = self._sync_ok(self.entry[b], int(b), int(a))

    def flat_masks(self) -> np.ndarray:
        """The action masks of every slot, ``(N, A, n_actions)`` int8 (the centralised views
        concatenate them over the agents)."""
        return self.mask

    def apply_discrete(self, idx, act):
        """Decode discrete actions ``act`` (``(N, A)`` ints; rows of ``idx`` are read).

        Returns ``(invalid, disconnect, reconnect, setting k or -1)``, each ``(N, A)``.
        """
        n, A = self.n, self.A
        invalid = np.zeros((n, A), dtype=bool)
        disc = np.zeros((n, A), dtype=bool)
        reco = np.zeros((n, A), dtype=bool)
        k = np.full((n, A), -1, dtype=np.int64)
        if self.iso_action >= 0:                       # isolate = disconnect + the tie, when legal
            rows = act[idx]
            iso = (rows == self.iso_action) & (self.mask[idx, :, self.iso_action] != 0) & self.alive[idx]
            self.isolating[:] = False
            self.isolating[idx] = iso
            if iso.any():
                act = act.copy()
                act[idx] = np.where(iso, self.K + 1, rows)
        kernels.decode_discrete(idx, act, self.mask, self.alive, self.K, self.setting, invalid, disc, reco, k)
        return invalid, disc, reco, k

    def apply_continuous(self, idx, x):
        """Decode continuous actions ``x`` (``(N, A, Pmax + 1)``; rows of ``idx`` are read).

        Stores the parameters of live agents; returns ``(invalid, disconnect, reconnect)``. With
        ``allow_disconnect=False`` the breaker channel opens nothing (and is not flagged invalid).
        """
        sel = slice(None) if idx.size == self.n else idx
        n, A = self.n, self.A
        live = self.alive[sel]
        conn = self.connected[sel]
        brk = x[sel, :, self.Pmax]
        disc = np.zeros((n, A), dtype=bool)
        reco = np.zeros((n, A), dtype=bool)
        invalid = np.zeros((n, A), dtype=bool)
        if self.cfg.allow_disconnect:
            disc[sel] = live & conn & (brk > BREAKER_OPEN)
        want = live & ~conn & (brk < BREAKER_CLOSE)
        ok = want & self.mask[sel, :, -1].astype(bool) if self.cfg.allow_reconnect else np.zeros_like(want)
        reco[sel] = ok
        invalid[sel] = want & ~ok
        self.params[sel] = np.where(live[:, :, None], x[sel, :, :self.Pmax], self.params[sel])
        return invalid, disc, reco

    # ---------------- step ----------------
    def step(self, idx, actions) -> StepResult:
        """Apply ``actions`` to the live slots ``idx`` and advance them by one control interval.

        ``actions``: discrete ``(N, A)`` ints; continuous ``(N, A, Pmax + 1)`` (parameters in
        ``[b, a, :P_a]``, the breaker channel in ``[b, a, Pmax]``); only rows ``idx`` are read.
        Returns a :class:`StepResult` (rows of slots not stepped are zero / False).
        """
        cfg, n, A = self.cfg, self.n, self.A
        idx = np.asarray(idx, dtype=np.int64)
        sel = slice(None) if idx.size == n else idx          # views instead of copies when all slots step
        if self.discrete:
            invalid, disc, reco, k = self.apply_discrete(idx, actions)
        else:
            invalid, disc, reco = self.apply_continuous(idx, actions)
        disc &= self.connected
        switching = disc.any() or reco.any()
        pools = self._pool_groups(self._groups(idx))
        for pool, bs, _ in pools:
            sim = pool.sim
            if self.discrete:
                kb = k[bs]
                if (kb >= 0).any():
                    self._write_settings(sim, bs, kb)
            else:
                self._write_params(sim, bs, self.params[bs])
            self._write_levers(sim, bs)
            if switching:
                if self.iso_action >= 0:
                    cut = bs[self.isolating[bs].any(axis=1)]
                    if cut.size:
                        sim.add_actions([(0.0, ("line", self.tie, False))], scenarios=cut, t0=sim.t)
                        self.tie_open[cut] = True
                for a in range(A):
                    off = bs[disc[bs, a]]
                    if off.size:
                        sim.set_online(self.agents[a], False, scenarios=off)
                    on = bs[reco[bs, a]]
                    if on.size:
                        if self.is_sofc[a]:
                            sim.resynchronise(self.agents[a], scenarios=on)
                        else:
                            sim.unwind_rotor(self.agents[a], scenarios=on)
                        sim.set_online(self.agents[a], True, scenarios=on)
        live = self.alive.copy()
        if switching:
            kernels.apply_switching(idx, disc, reco, self.connected, self.off_since, self.les, self.steps,
                                    cfg.control_interval)
        reward = np.zeros((n, A))
        term = np.zeros((n, A), dtype=bool)
        trunc = np.zeros((n, A), dtype=bool)
        outside = np.zeros((n, A))
        verdict = np.zeros(n, dtype=np.int64)
        done = self.done.copy()
        ms = self.machine_slots
        for pool, bs, members in pools:
            tr = pool.sim.advance(cfg.control_interval, keep=False)
            sim = pool.sim
            pool.ensure(bs)
            stopped = (sim.status != ST_OK) & (sim.status != ST_PARKED)
            kernels.post_step(bs, (tr.vt, tr.omega, tr.pe, tr.qe, tr.delta),
                              (sim.j_speed, stopped, sim._cur, pool.lab, pool.lab_inf),
                              (ms, self.connected, disc, live, self.j_prev, self.j_lca, self.win, self.under,
                               self.over, self.collapse_t, self.freq_t, self.angle, self.sep_deg, self.steps,
                               self.alive), _ENVELOPE, self._settings,
                              (reward, term, trunc, outside, verdict, done))
            for e, ebs in members:
                self._after_advance(e, ebs, tr)
            if self.record_all:
                vb = tr.vphasor[bs, -1]
                ok = np.all(np.isfinite(vb), axis=1)
                self.vbus[bs[ok]] = vb[ok]
                om = tr.omega[bs, -1]
                ok = np.all(np.isfinite(om), axis=1)
                self.omega_all[bs[ok]] = om[ok]
        self.done[sel] = done[sel]
        for b in np.flatnonzero(verdict):
            self.verdict[b] = _VERDICTS[verdict[b]]
            if verdict[b] == kernels.V_DIVERGED:
                self.status_text[b] = self.entry[b].sim.status_text(int(b))
        ended = idx[done[idx]]
        for pool, bs, _ in self._pool_groups(self._groups(ended)) if ended.size else ():
            pool.sim.park(bs)                   # an ended episode costs nothing until its slot is reset
            pool.active[bs] = False
        if self.discrete or cfg.allow_reconnect:
            self._update_masks(idx)
        stepped = np.zeros(n, dtype=bool)
        stepped[idx] = True
        return self._finish_step(idx, StepResult(reward, term, trunc, invalid, outside, stepped))

    def _write_levers(self, sim, bs) -> None:
        """Write references other than the stabiliser settings into scenarios ``bs`` of ``sim``
        before it advances (none here; the v1 core's fuel and voltage references)."""

    def _after_advance(self, e, bs, tr) -> None:
        """Read the interval's records ``tr`` of slots ``bs`` of ``e`` (nothing here; v1: its cost)."""

    def _finish_step(self, idx, res: StepResult) -> StepResult:
        """The step's result (unchanged here; the v1 core puts its cost reward in)."""
        return res

    def _pool_groups(self, groups):
        """``[(pool, slots, [(entry, its slots), ...]), ...]``: the entries of ``groups``
        (:meth:`_groups`) gathered by the Simulator they run in."""
        if len(self.pools) == 1 or len(groups) == 1:
            pool = groups[0][0].pool
            bs = groups[0][1] if len(groups) == 1 else np.sort(np.concatenate([b for _, b in groups]))
            return [(pool, bs, groups)]
        out = {}
        for e, bs in groups:
            out.setdefault(id(e.pool), (e.pool, []))[1].append((e, bs))
        return [(pool, np.sort(np.concatenate([bs for _, bs in members])), members)
                for pool, members in out.values()]

    def _groups(self, idx):
        """``[(entry, slots), ...]``: the operating points of the slots ``idx`` (in the order
        the core met them), each with its slots in the order of ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        codes = self._entry_code[idx]
        if len(self.sims) == 1 or (codes == codes[0]).all():
            return [(self.entry[idx[0]], idx)]
        order = np.argsort(codes, kind="stable")
        sc = codes[order]
        cut = np.flatnonzero(sc[1:] != sc[:-1]) + 1
        lo, hi = np.concatenate(([0], cut)), np.concatenate((cut, [idx.size]))
        return [(self.entry[idx[order[a]]], idx[order[a:b]]) for a, b in zip(lo.tolist(), hi.tolist())]

    # ---------------- observations ----------------
    def local_obs(self, emergency: bool = None) -> np.ndarray:
        """Local observations of all slots, ``(N, A, S_max)`` float32 (agent ``a``'s vector is
        ``[:, a, :spec.size[agent]]``; the rest is zero padding). ``emergency`` (default: the
        ``emergency_obs`` option) includes the LES/GES channels."""
        cfg = self.cfg
        emergency = cfg.emergency_obs if emergency is None else emergency
        out = self._obs_e if emergency else self._obs_l
        kernels.build_obs(self.win, self.sn, self.connected, self.discrete, self.setting, self.params, self.sizes_p,
                          self.steps, self.t_dist, cfg.control_interval, cfg.horizon, self.les, emergency, out)
        return out.astype(np.float32)

    def state_obs(self) -> np.ndarray:
        """Global state of all slots, ``(N, state_size)`` float32 (``observation`` module)."""
        cfg = self.cfg
        kernels.build_state(self.win, self.sn, self.connected, self.discrete, self.setting, self.params, self.sizes_p,
                            self.steps, self.t_dist, cfg.control_interval, cfg.horizon, self.les, self.angle,
                            self.sep_deg, self._state)
        return self._state.astype(np.float32)

    def infos(self, b: int, invalid=None, outside=None) -> list:
        """The ``infos`` entries of every agent of slot ``b`` (``docs/environments.md``)."""
        A = self.A
        j = self.j_lca[b].tolist()
        les = self.les[b].tolist()
        conn = self.connected[b].tolist()
        setting = self.setting[b].tolist()
        inv = [False] * A if invalid is None else invalid.tolist()
        out_s = [0.0] * A if outside is None else outside.tolist()
        ges = all(les)
        common = {"verdict": self.verdict[b], "max_sep_deg": float(self.sep_deg[b]), "ges": ges,
                  "t": float(self.steps[b] * self.cfg.control_interval), "scenario": self.scenario[b]}
        if self.verdict[b] == VERDICT_DIVERGED:
            common["detail"] = self.status_text[b]
        res = []
        for a in range(A):
            d = {"j_lca": j[a], "les": les[a], "connected": conn[a], "setting": setting[a],
                 "outside_envelope_s": out_s[a], "invalid_action": inv[a], **common}
            if self.discrete:
                d["action_mask"] = self.mask[b, a].copy()
            res.append(d)
        return res


_SOFC_COLS = [L.COLUMNS["SOFC"][f] for f in SOFC_GAINS]
_ENVELOPE = envelope()
_VERDICTS = {kernels.V_RUNNING: VERDICT_RUNNING, kernels.V_STABLE: VERDICT_STABLE, kernels.V_LOS: VERDICT_LOS,
             kernels.V_COLLAPSE: VERDICT_COLLAPSE, kernels.V_DIVERGED: VERDICT_DIVERGED,
             kernels.V_ALL_OFF: VERDICT_ALL_OFF, kernels.V_FREQ: VERDICT_FREQ}
_IEEEST = L.COLUMNS["IEEEST"]
_PSS3_COLS = [_IEEEST[f] for f in ("T1", "T2", "T3", "T4", "KS", "u")]


def _machine_model(case, gid) -> str:
    for m in by_group("synchronous"):
        if any(r["idx"] == gid for r in case.records(m)):
            return m
    raise KeyError(f"machine {gid!r} not in case {case.name}")
