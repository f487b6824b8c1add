"""Guided particle swarm optimisation (GPSO): controller design by batched nonlinear simulation.

Dissertation section 3.4.4 (Figs. 3.14-3.16) and Appendix D: every particle (a vector of
controller parameters) is scored by a nonlinear simulation of the chosen disturbance(s); guided
constraints on the monitored signals are checked at every integration step, and a particle whose
signals leave the envelope is stopped there and scored infeasible (Appendix D's fitness 0).
Here the whole swarm, times every disturbance, is ONE batched :class:`~dgenv.sim.engine.Simulator`:
``B = n_particles * n_disturbances`` scenarios advance together in short chunks; after each chunk
the records of every step are checked against the envelopes and violators are stopped (the
engine skips stopped scenarios, so a bad particle stops costing time as soon as it fails).

Pieces:
- :class:`PSSDesign` / :class:`LFPIDesign`: which controller of which DG, which parameters are
  free (the 6-parameter PSS ``KS, T1, T2, T3, T4, TW``, the 3-parameter form ``KS, GAMMA, SIGMA``
  of section 4.3.2, or any subset) and their bounds;
- :class:`Envelope` and :class:`GuidedConstraints`: the speed-deviation and terminal-voltage
  envelopes (functions of the time since the disturbance), the rotor-angle band and the
  real-power limits;
- :class:`GPSOProblem`: callable ``f(X) -> (J, feasible)`` for :func:`dgenv.baselines.pso.pso`;
  with ``min_damping`` it also rejects, before simulating them, the particles whose linearised
  system at the operating point has a mode damped less than that (a sustained oscillation the
  index over the short design run and the envelopes do not see; docs/gpso.md), and, for a
  disturbance that leaves the network changed (a line open, a load lost, a machine tripped),
  also at the post-disturbance operating point (:class:`PostDisturbancePoint`);
- :func:`design`: runs PSO on a problem and returns a :class:`DesignResult` (settings, J, the
  constraint record, convergence history), written as JSON by :meth:`DesignResult.save`; with
  ``initial`` the swarm starts from given positions, e.g. the settings in force
  (:meth:`GPSOProblem.position`, :meth:`GPSOProblem.seed_positions`).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..atomic import atomic_open
from ..metrics import INDICES, performance_index, speed_deviation
from ..scenarios import Scenario, system_for
from ..sim import models
from ..sim.engine import Simulator
from ..sim.events import GenSwitch, LineSwitch, LoadStep
from ..sim.kernel import ST_GUIDED, ST_OK
from .pso import pso

SCHEMA_VERSION = 1
PSS_FIELDS = ("KS", "T1", "T2", "T3", "T4", "TW")
PSS3_FIELDS = ("KS", "GAMMA", "SIGMA")
# Default bounds. The 3-parameter ranges of gamma and sigma are Tables 4.5/4.6's; the gain range
# is ours: Tables 4.5/4.6 give Ks in [0, 400] in PAT's gain units, and with this suite's IEEEST
# (speed in pu, output in pu of the exciter reference) a gain above ~10 destabilises the feeder's
# ~8 Hz exciter-PSS mode (docs/cases.md), so [0, 20] spans the useful range. The time-constant
# ranges are Table 3.5's (section 3.4.5). Users pass their own.
PSS_BOUNDS = {"KS": (0.0, 20.0), "T1": (0.06, 1.0), "T2": (0.01, 0.2), "T3": (0.06, 1.0), "T4": (0.01, 0.2),
              "TW": (1.0, 10.0), "GAMMA": (0.1, 10.0), "SIGMA": (1.0, 12.0)}
LFPI_BOUNDS = {"kp": (0.0, 0.1), "ki": (0.001, 0.8)}
NEWTON_TOL = 1e-9          # 1/s: max |dx/dt| / scale at which the post-disturbance Newton solve stops
NEWTON_MAX_ITER = 25       # Newton iterations before a post-disturbance equilibrium counts as not found
SEED_TOL = 1e-9            # relative to a bound's range: seeds this close outside a bound are moved onto it
INITIAL_IN_FORCE = "in-force"


def _controller_of(case, model: str, gen) -> str:
    """idx of the ``model`` record (IEEEST or LFPI) acting on machine ``gen``: the one whose
    link (``avr``, ``gov``) names a controller (an exciter, a governor) of ``gen``."""
    (link,) = models.spec(model).links
    machine_of = {r["idx"]: r["syn"] for m in link.target for r in case.records(m)}
    for r in case.records(model):
        if machine_of.get(r[link.name]) == gen:
            return r["idx"]
    raise ValueError(f"gen {gen!r}: case {case.name} has no {model} acting on it")


@dataclass(frozen=True)
class PSSDesign:
    """Stabiliser (IEEEST) parameters of machine ``gen`` to design.

    ``form``: ``"6"`` frees ``KS, T1, T2, T3, T4, TW`` (the washout ``T5 = T6 = TW``), ``"3"``
    frees ``KS, GAMMA, SIGMA`` (``T1 = T3 = gamma*T2``, ``T2 = T4 = 1/(sigma*sqrt(gamma))``,
    section 4.3.2; :func:`dgenv.sim.models.ieeest.from_ks_gamma_sigma`), ``"custom"`` frees the
    fields in ``free``. ``fixed`` sets other fields (e.g. ``{"T2": 0.05, "T4": 0.05, "TW": 5}``
    for section 3.4.5); ``bounds`` overrides :data:`PSS_BOUNDS` per field.
    """

    gen: str
    form: str = "6"
    free: tuple = ()
    fixed: dict = field(default_factory=dict)
    bounds: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.form not in ("6", "3", "custom"):
            raise ValueError(f"PSSDesign.form: must be '6', '3' or 'custom', got {self.form!r}")
        names = self.names
        allowed = PSS3_FIELDS if self.form == "3" else PSS_FIELDS
        bad = [f for f in names if f not in allowed] + [f for f in self.fixed if f not in PSS_FIELDS]
        if bad or not names:
            raise ValueError(f"PSSDesign.free/fixed: unknown or empty fields {bad} (allowed: {allowed})")
        for f, (lo, hi) in self.bounds.items():
            if f not in names or not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"PSSDesign.bounds[{f!r}]: must be a free field with finite lo < hi")

    @property
    def names(self) -> tuple:
        return {"6": PSS_FIELDS, "3": PSS3_FIELDS}.get(self.form, tuple(self.free))

    def bounds_rows(self) -> list:
        return [tuple(self.bounds.get(f, PSS_BOUNDS[f])) for f in self.names]

    def fields(self, X: np.ndarray) -> dict:
        """IEEEST field values (arrays over particles) of the parameter columns ``X``."""
        vals = {n: X[:, k] for k, n in enumerate(self.names)}
        out = {k: np.full(len(X), float(v)) for k, v in self.fixed.items()}
        if self.form == "3":
            t2 = 1.0 / (vals["SIGMA"] * np.sqrt(vals["GAMMA"]))
            out.update(KS=vals["KS"], T1=vals["GAMMA"] * t2, T2=t2, T3=vals["GAMMA"] * t2, T4=t2)
        else:
            out.update(vals)
        if "TW" in out:
            tw = out.pop("TW")
            out["T5"], out["T6"] = tw, tw
        return out

    def apply(self, sim, case, X: np.ndarray, scenarios) -> None:
        idx = _controller_of(case, "IEEEST", self.gen)
        for f, v in self.fields(X).items():
            sim.set_param("IEEEST", idx, f, v, scenarios)
        sim.set_param("IEEEST", idx, "u", 1.0, scenarios)

    def position(self, get) -> list:
        """The free parameters (:attr:`names` order, their units: KS in pu/pu, time constants
        in s, GAMMA dimensionless, SIGMA in rad/s) that give the IEEEST fields ``get(field)``;
        the inverse of :meth:`fields` (the PSS's on/off flag ``u`` is not a parameter). The
        3-parameter form needs T1 = T3 and T2 = T4 > 0 (gamma = T1/T2, sigma = 1/(T2 sqrt(gamma)));
        TW needs T5 = T6. ValueError otherwise."""
        names = self.names
        out = {}
        if self.form == "3":
            t1, t2, t3, t4 = (float(get(f)) for f in ("T1", "T2", "T3", "T4"))
            same = math.isclose(t1, t3, rel_tol=1e-9) and math.isclose(t2, t4, rel_tol=1e-9)
            if not (t2 > 0.0 and t1 > 0.0 and same):
                raise ValueError(f"PSS of {self.gen}: T1..T4 = {t1:g}, {t2:g}, {t3:g}, {t4:g} s are not of the "
                                 "3-parameter form (T1 = T3 > 0, T2 = T4 > 0)")
            gamma = t1 / t2
            out = {"KS": float(get("KS")), "GAMMA": gamma, "SIGMA": 1.0 / (t2 * math.sqrt(gamma))}
        else:
            for n in names:
                if n == "TW":
                    t5, t6 = float(get("T5")), float(get("T6"))
                    if not math.isclose(t5, t6, rel_tol=1e-9):
                        raise ValueError(f"PSS of {self.gen}: T5 = {t5:g} s and T6 = {t6:g} s differ; TW sets both")
                    out["TW"] = t5
                else:
                    out[n] = float(get(n))
        return [out[n] for n in names]


@dataclass(frozen=True)
class LFPIDesign:
    """Load-following PI (Fig. 4.1) of machine ``gen``: ``kp`` and/or ``ki`` (``kw = 1000 ki``)."""

    gen: str
    free: tuple = ("kp", "ki")
    bounds: dict = field(default_factory=dict)

    def __post_init__(self):
        bad = [f for f in self.free if f not in LFPI_BOUNDS]
        if bad or not self.free:
            raise ValueError(f"LFPIDesign.free: unknown or empty fields {bad} (allowed: {tuple(LFPI_BOUNDS)})")

    @property
    def names(self) -> tuple:
        return tuple(self.free)

    def bounds_rows(self) -> list:
        return [tuple(self.bounds.get(f, LFPI_BOUNDS[f])) for f in self.names]

    def fields(self, X: np.ndarray) -> dict:
        out = {n: X[:, k] for k, n in enumerate(self.names)}
        if "ki" in out:
            out["kw"] = 1000.0 * out["ki"]
        return out

    def apply(self, sim, case, X: np.ndarray, scenarios) -> None:
        idx = _controller_of(case, "LFPI", self.gen)
        for f in ("kw", "kp", "ki"):
            if f in self.fields(X):
                sim.set_param("LFPI", idx, f, self.fields(X)[f], scenarios)

    def position(self, get) -> list:
        """The free gains (kp in pu/pu, ki in 1/s) of the LFPI fields ``get(field)``."""
        return [float(get(n)) for n in self.names]


@dataclass(frozen=True)
class Envelope:
    """A band ``lower(tau) <= signal <= upper(tau)``, piecewise linear in the time ``tau`` (s)
    since the first disturbance, constant beyond the last point; before the disturbance the
    first point's band applies."""

    tau: tuple
    lower: tuple
    upper: tuple

    def __post_init__(self):
        n = len(self.tau)
        if n == 0 or len(self.lower) != n or len(self.upper) != n:
            raise ValueError("Envelope: tau, lower and upper must be non-empty and of equal length")
        if np.any(np.diff(self.tau) <= 0):
            raise ValueError("Envelope.tau: must be strictly increasing")
        if np.any(np.asarray(self.lower) > np.asarray(self.upper)):
            raise ValueError("Envelope: lower must be <= upper at every point")

    def band(self, tau: np.ndarray):
        return np.interp(tau, self.tau, self.lower), np.interp(tau, self.tau, self.upper)


def default_speed_envelope() -> Envelope:
    """|omega - 1| within 0.05 pu for the first second after the disturbance, narrowing to
    0.01 pu at 3 s (Figs. 3.19, 4.16 show such funnels; their numbers are lost in the text)."""
    return Envelope((0.0, 1.0, 3.0), (-0.05, -0.05, -0.01), (0.05, 0.05, 0.01))


def default_voltage_envelope(t_clear: float) -> Envelope:
    """Terminal voltage free during the fault and 0.3 s after clearing (``t_clear`` s after
    the disturbance), then within 0.7-1.2 pu until 1 s after clearing, then 0.85-1.15 pu."""
    c = max(float(t_clear), 0.0)
    return Envelope((0.0, c + 0.3, c + 0.3001, c + 1.0, c + 1.0001),
                    (0.0, 0.0, 0.7, 0.7, 0.85), (2.0, 2.0, 1.2, 1.2, 1.15))


@dataclass(frozen=True)
class GuidedConstraints:
    """The GPSO's guided constraints (section 3.4.4), each optional (None switches it off).

    ``speed``: envelope on ``omega - 1`` (pu); ``voltage``: envelope on the terminal voltage
    (pu); ``angle_deg``: ``(lo, hi)`` band on the rotor angle (degrees) relative to
    ``angle_reference`` (see :func:`dgenv.metrics.angle_deviation`: the network frame with an
    infinite bus, else the centre of angle; the default is +-200 degrees; section 3.4.5
    uses -50..150 relative to machine 1; with ``"auto"`` an island cut off from the infinite bus
    drifts in the network frame, so pass ``"coi"`` for disturbances that island DGs); ``pe_pu``:
    ``(lo, hi)`` on the real power in pu of the machine's own rating (default -1.5..3: the first
    swing after a 150 ms fault on the feeder reaches about 2x rating and is normal; beyond 3x a
    pole slip is under way); ``gens``: machines watched (default: those being designed);
    ``speed_reference``: what the speed envelope is measured from
    (:func:`dgenv.metrics.speed_deviation`: ``"nominal"`` or ``"coi"`` for a system without
    frequency control).
    """

    speed: Envelope = None
    voltage: Envelope = None
    angle_deg: tuple = (-200.0, 200.0)
    angle_reference: str = "auto"
    pe_pu: tuple = (-1.5, 3.0)
    gens: tuple = None
    speed_reference: str = "nominal"

    @classmethod
    def default(cls, t_clear: float, **overrides) -> "GuidedConstraints":
        kw = dict(speed=default_speed_envelope(), voltage=default_voltage_envelope(t_clear))
        kw.update(overrides)
        return cls(**kw)

    def to_dict(self) -> dict:
        env = lambda e: None if e is None else {"tau": list(e.tau), "lower": list(e.lower), "upper": list(e.upper)}  # noqa: E731
        return {"speed": env(self.speed), "voltage": env(self.voltage), "angle_deg": self.angle_deg,
                "angle_reference": self.angle_reference, "pe_pu": self.pe_pu,
                "gens": None if self.gens is None else list(self.gens), "speed_reference": self.speed_reference}


@dataclass
class Evaluation:
    """Scores of one batch of particles: ``J`` (+inf where infeasible), ``feasible``, and per
    particle the first violated constraint (``""`` if none) with its time (s)."""

    J: np.ndarray
    feasible: np.ndarray
    violation: list
    t_violation: np.ndarray
    wall_s: float
    damping: np.ndarray = None       # per particle: smallest small-signal margin over the points checked
    damping_pre: np.ndarray = None   # per particle: margin at the pre-disturbance operating point
    damping_post: np.ndarray = None  # (particles, checked post-disturbance points); NaN where not reached


@dataclass
class PostDisturbancePoint:
    """The operating point after a scenario's disturbances, for the small-signal check.

    A scenario whose events leave the network different from the pre-disturbance one (a fault
    cleared by opening its line, a line lost and not reclosed, a load lost or stepped and not
    restored, a machine tripped) settles, if at all, at another equilibrium. ``scenario``: index
    into ``GPSOProblem.scenarios`` (``scenario_id`` its id); ``lines_opened`` / ``lines_closed``:
    case idx of the lines whose state differs at the end; ``loads_changed``: ``(bus idx, load
    scale)`` of the buses whose load multiplier differs at the end (0 for a lost load);
    ``machines_switched``: ``(machine idx, online)`` of the machines whose connection differs;
    ``events``: simulator events at t = 0 s that put a fresh Simulator into the final
    network condition (lines, load scales, machine connections); ``x``: the equilibrium there,
    (ng, NSTATE), found by Newton's method from the pre-disturbance state with the controllers'
    references unchanged (None when it is not checked); ``residual``: its max |dx/dt| / scale
    (1/s); ``iterations``: Newton iterations; ``reason``: why it is not checked ("" when it is).
    The equilibrium does not depend on the PSS parameters (the washout's output is zero there)
    nor on the LFPI gains (its integrator holds the power reference), so one point serves every
    particle; each particle's residual is checked again before its margin counts.
    """

    scenario: int
    scenario_id: str
    lines_opened: tuple
    lines_closed: tuple
    events: tuple
    loads_changed: tuple = ()
    machines_switched: tuple = ()
    x: np.ndarray = None
    residual: float = math.nan
    iterations: int = 0
    reason: str = ""

    @property
    def checked(self) -> bool:
        return self.x is not None

    def to_dict(self) -> dict:
        return {"scenario": self.scenario_id, "lines_opened": list(self.lines_opened),
                "lines_closed": list(self.lines_closed), "loads_changed": [list(p) for p in self.loads_changed],
                "machines_switched": [list(p) for p in self.machines_switched], "checked": self.checked,
                "residual": float(self.residual) if math.isfinite(self.residual) else None,
                "iterations": self.iterations, "reason": self.reason}


def final_condition(system, scenario: Scenario):
    """The network condition (:class:`~dgenv.sim.system.Condition`) of ``system`` after every
    event of ``scenario``, applied in time order."""
    acts = sorted(((t, a) for e in scenario.sim_events(system.net) for t, a in e.actions()), key=lambda p: p[0])
    cond = system.initial_condition()
    for _, action in acts:
        cond = system.apply(cond, action)
    return cond


def _condition_events(system, cond) -> tuple:
    """Events at t = 0 s that take a Simulator of ``system`` from its initial condition to ``cond``."""
    c0, net = system.initial_condition(), system.net
    out = [LineSwitch(net.line_ids[k], 0.0, close=bool(on))
           for k, (on, was) in enumerate(zip(cond.line_on, c0.line_on)) if on != was]
    out += [LoadStep(0.0, float(sc), bus=net.bus_ids[i])
            for i, (sc, was) in enumerate(zip(cond.load_scale, c0.load_scale)) if sc != was]
    out += [GenSwitch(system.gen_ids[g], 0.0, online=bool(on))
            for g, (on, was) in enumerate(zip(cond.gen_on, c0.gen_on)) if on != was]
    return tuple(out)


def _islanded(system, cond) -> str:
    """Why ``cond`` has no common-frequency equilibrium by its topology ("" if it may have one):
    an on-line synchronous machine cut off from the infinite bus, or, without one, the machines
    split into several islands."""
    labels = system.islands(cond.line_on)
    sync = [g for g in system.sync_slots if cond.gen_on[g]]
    if len(system.infinite_bus):
        live = set(labels[system.infinite_bus].tolist())
        cut = [str(system.gen_ids[g]) for g in sync if labels[system.gen_bus[g]] not in live]
        return f"islands {', '.join(cut)} from the infinite bus" if cut else ""
    groups = {int(labels[system.gen_bus[g]]) for g in sync}
    return f"splits the synchronous machines into {len(groups)} islands" if len(groups) > 1 else ""


def _residual(sim, idx: np.ndarray) -> tuple:
    f = sim.derivatives(0).reshape(-1)
    x = sim.x[0].reshape(-1)
    return f, float(np.max(np.abs(f[idx]) / np.maximum(1.0, np.abs(x[idx])))) if idx.size else 0.0


def post_disturbance_equilibrium(sim, x_start, *, tol: float = NEWTON_TOL, max_iter: int = NEWTON_MAX_ITER):
    """Newton's method for ``f(x) = 0`` on scenario 0 of ``sim`` (its present network condition and
    parameters) from the state ``x_start`` (ng, NSTATE). Each step solves ``A dx = -f`` on the
    active states with the finite-difference state matrix (:func:`dgenv.smallsignal.linearise_batch`;
    least squares, so the zero modes of a system without an infinite bus do not make it singular).
    Returns ``(x, residual, iterations)``: ``x`` None when the residual (max |dx/dt| / scale,
    1/s) has not fallen below ``tol`` after ``max_iter`` steps or stops being finite."""
    from ..smallsignal import active_state_mask, linearise_batch

    sim.x[0] = x_start
    idx = np.flatnonzero(active_state_mask(sim, 0).reshape(-1))
    f, r = _residual(sim, idx)
    for it in range(max_iter):
        if r < tol:
            return sim.x[0].copy(), r, it
        A, _ = linearise_batch(sim, [0], check_equilibrium=False)[0]
        dx = np.linalg.lstsq(A, f[idx], rcond=None)[0]
        x = sim.x[0].reshape(-1).copy()
        x[idx] -= dx
        if not np.all(np.isfinite(x)):
            return None, math.inf, it + 1
        sim.x[0] = x.reshape(sim.x[0].shape)
        f, r = _residual(sim, idx)
        if not math.isfinite(r):
            return None, math.inf, it + 1
    return (sim.x[0].copy(), r, max_iter) if r < tol else (None, r, max_iter)


class GPSOProblem:
    """Batched GPSO objective: ``problem(X) -> (J, feasible)``, X of shape ``(n, n_dims)``.

    ``scenarios``: the disturbances to design for (Scenario objects; all at one operating
    point); J is summed over them and a particle is feasible only if it keeps every constraint
    in every scenario. ``designs``: PSSDesign / LFPIDesign blocks; the parameter vector is
    their free parameters in order (:attr:`names`). ``index``: a key of
    :data:`dgenv.metrics.INDICES`, with ``alpha``, ``beta`` for eqs. 3.10 / 5.1, over the
    machines ``index_gens`` (default: the designed ones). ``t_end``: simulated time (s);
    ``chunk``: how often (s) violators are stopped (every step is still checked). ``system``:
    a prepared :class:`~dgenv.sim.system.DynamicSystem` to use instead of the scenarios'
    operating point (e.g. a case with controllers added); its case name must match.
    ``speed_reference``, ``angle_reference``: the index's deviations
    (:func:`dgenv.metrics.performance_index`). ``base_settings``: ``{model: {idx: {field:
    value}}}`` applied to every particle before its own parameters (the other DGs' settings
    when one DG is designed given the others', section 3.5.3).

    ``min_damping``: small-signal damping check (None: off, the default). Each particle's
    system (its parameters and ``base_settings``) is linearised at the operating point before
    it is simulated (:func:`dgenv.smallsignal.damping_batch`), and a particle with a mode
    damped less than ``min_damping`` (a damping ratio, e.g. 0.05), an unstable real mode, or an
    initial point that is no equilibrium is infeasible ("small-signal damping") and is not
    simulated. ``damping_band``: the frequencies (Hz) of the oscillatory modes checked
    (default every one; real modes always count). About 1 ms per particle on the feeders.
    ``post_disturbance`` (default True, with ``min_damping`` only): for every scenario that
    leaves the network changed (a fault cleared by opening its line, a lost line, a lost load
    not restored, a tripped machine), each particle that
    passes at the pre-disturbance point is also linearised at the post-disturbance equilibrium
    (:class:`PostDisturbancePoint`, listed in :attr:`post_points`) and must pass there too
    (violation "small-signal damping after the disturbance"). A point the network cannot have
    (a synchronous machine islanded from the infinite bus) or where Newton's method finds no
    equilibrium is not checked; its ``reason`` says why.
    """

    def __init__(self, scenarios, designs, *, index: str = "eq4.1", alpha: float = 1.0, beta: float = 1.0,
                 index_gens=None, constraints: GuidedConstraints = None, t_end: float = 5.0, chunk: float = 0.05,
                 dt: float = None, system=None, speed_reference: str = "nominal", angle_reference="auto",
                 base_settings: dict = None, min_damping: float = None, damping_band=(0.0, math.inf),
                 post_disturbance: bool = True):
        scenarios = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
        if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
            raise ValueError("scenarios: need one or more dgenv.scenarios.Scenario objects")
        ops = {s.operating_point for s in scenarios}
        if len(ops) != 1:
            raise ValueError(f"scenarios: all must share one operating point, got {sorted(ops)}")
        if not designs:
            raise ValueError("designs: need at least one PSSDesign or LFPIDesign")
        if index not in INDICES:
            raise ValueError(f"index: must be one of {sorted(INDICES)}, got {index!r}")
        self.scenarios, self.designs = scenarios, list(designs)
        op = ops.pop()
        if system is not None and system.case.name.split("@")[0] != op[0]:
            raise ValueError(f"system: built from case {system.case.name}, the scenarios are for {op[0]}")
        self.system = system if system is not None else system_for(*op)
        self.case = self.system.case
        gens = list(self.system.gen_ids)
        for d in self.designs:
            if d.gen not in gens:
                raise ValueError(f"designs: gen {d.gen!r} is not a machine of {self.case.name} ({gens})")
            _controller_of(self.case, "IEEEST" if isinstance(d, PSSDesign) else "LFPI", d.gen)
        designed = tuple(dict.fromkeys(d.gen for d in self.designs))
        self.index, self.alpha, self.beta = index, float(alpha), float(beta)
        self.speed_reference, self.angle_reference = speed_reference, angle_reference
        self.base_settings = base_settings or {}
        if min_damping is not None:
            if isinstance(min_damping, bool) or not isinstance(min_damping, (int, float, np.floating)) \
                    or not 0.0 <= float(min_damping) < 1.0:
                raise ValueError(f"min_damping: must be a damping ratio in [0, 1) or None, got {min_damping!r}")
            min_damping = float(min_damping)
        self.min_damping = min_damping
        try:
            lo, hi = (float(v) for v in damping_band)
        except (TypeError, ValueError):
            raise ValueError(f"damping_band: expected (low, high) in Hz, got {damping_band!r}") from None
        if not 0.0 <= lo < hi:
            raise ValueError(f"damping_band: need 0 <= low < high (Hz), got {damping_band!r}")
        self.damping_band = (lo, hi)
        self.index_gens = tuple(index_gens) if index_gens else designed
        t_clear = max((s.t_cleared or 0.0) - (s.t_disturbance or 0.0) for s in scenarios)
        self.constraints = constraints if constraints is not None else GuidedConstraints.default(t_clear)
        self.watch = [gens.index(g) for g in (self.constraints.gens or designed)]
        self.t_end, self.chunk = float(t_end), float(chunk)
        self.dt = dt if dt is not None else Simulator(self.system, record="none").dt
        self.names = [f"{d.gen}.{n}" for d in self.designs for n in d.names]
        self.bounds = np.array([b for d in self.designs for b in d.bounds_rows()], dtype=float)
        if not isinstance(post_disturbance, bool):
            raise ValueError(f"post_disturbance: must be True or False, got {post_disturbance!r}")
        self.post_disturbance = post_disturbance
        self.post_points = self._post_points() if min_damping is not None and post_disturbance else []
        self.calls = 0
        self.last = None

    def _post_points(self) -> list:
        """:class:`PostDisturbancePoint` of every scenario whose events leave its network changed
        (lines, loads or machine connections; faults are always cleared by the end)."""
        out = []
        sys_, net = self.system, self.system.net
        c0 = sys_.initial_condition()
        for j, scn in enumerate(self.scenarios):
            cond = final_condition(sys_, scn)
            if (cond.line_on, cond.load_scale, cond.gen_on) == (c0.line_on, c0.load_scale, c0.gen_on):
                continue
            pairs = list(enumerate(zip(cond.line_on, c0.line_on)))
            opened = tuple(net.line_ids[k] for k, (on, was) in pairs if was and not on)
            closed = tuple(net.line_ids[k] for k, (on, was) in pairs if on and not was)
            loads = tuple((net.bus_ids[i], float(sc)) for i, (sc, was) in enumerate(zip(cond.load_scale, c0.load_scale))
                          if sc != was)
            gens = tuple((sys_.gen_ids[g], bool(on)) for g, (on, was) in enumerate(zip(cond.gen_on, c0.gen_on))
                         if on != was)
            point = PostDisturbancePoint(j, scn.id, opened, closed, _condition_events(sys_, cond), loads, gens)
            what = " and ".join([f"opening line {', '.join(map(str, opened))}"] * bool(opened)
                                + [f"closing line {', '.join(map(str, closed))}"] * bool(closed)
                                + [f"the load at bus {b} scaled to {sc:g}" for b, sc in loads]
                                + [f"{'connecting' if on else 'tripping'} {g}" for g, on in gens])
            why = _islanded(sys_, cond)
            if why:
                point.reason = f"{what} {why}: no post-disturbance equilibrium; checked before the disturbance only"
            else:
                sim = self._post_simulator(point, 1)
                apply_settings(sim, self.base_settings)
                x, point.residual, point.iterations = post_disturbance_equilibrium(sim, sys_.x0)
                if x is None:
                    point.reason = (f"after {what}, Newton's method found no equilibrium (residual "
                                    f"{point.residual:.3g} 1/s after {point.iterations} iterations); "
                                    "checked before the disturbance only")
                point.x = x
            out.append(point)
        return out

    def _post_simulator(self, point: PostDisturbancePoint, n: int) -> Simulator:
        """A Simulator of ``n`` scenarios in ``point``'s network condition (one step taken to
        switch it in), its states at ``point.x`` when known."""
        sim = Simulator(self.system, batch=n, dt=self.dt, record="none")
        sim.add_events(point.events)
        if point.x is not None:
            sim.x[:] = point.x
        sim.advance(self.dt)
        if point.x is not None:
            sim.x[:] = point.x
        return sim

    def settings_in_force(self) -> dict:
        """``{model: {idx: {field: value}}}`` of the designed controllers before any particle's
        parameters are applied: ``base_settings`` over the case's own records (IEEEST fields KS
        in pu/pu, T1-T6 in s; LFPI kp in pu/pu, ki in 1/s, kw)."""
        out = {}
        for d in self.designs:
            model = "IEEEST" if isinstance(d, PSSDesign) else "LFPI"
            idx = _controller_of(self.case, model, d.gen)
            rec = next(r for r in self.case.records(model) if r["idx"] == idx)
            fields = {k: float(v) for k, v in rec.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
            fields.update(self.base_settings.get(model, {}).get(idx, {}))
            out.setdefault(model, {})[idx] = fields
        return out

    def position(self, settings: dict = None) -> np.ndarray:
        """The parameter vector (:attr:`names`, units of :attr:`bounds`) that reproduces the
        controller settings ``settings`` (``{model: {idx: {field: value}}}``, as a design's
        ``settings``); fields it lacks come from :meth:`settings_in_force`, so ``position()``
        is the settings in force. Not clipped to the bounds; ValueError where a design block
        cannot express them (:meth:`PSSDesign.position`)."""
        force = self.settings_in_force()
        settings = settings or {}
        x = []
        for d in self.designs:
            model = "IEEEST" if isinstance(d, PSSDesign) else "LFPI"
            idx = _controller_of(self.case, model, d.gen)
            given, known = settings.get(model, {}).get(idx, {}), force[model][idx]
            x += d.position(lambda f, g=given, k=known: g[f] if f in g else k[f])
        return np.array(x, dtype=float)

    def seed_positions(self, candidates) -> tuple:
        """``(X, notes)``: the positions (k, n_dims) of the candidate settings (each as for
        :meth:`position`; ``None`` or ``{}`` is the settings in force) that the design can
        express inside its bounds, in order, duplicates dropped; a value within
        :data:`SEED_TOL` of the range outside a bound (round-off) is moved onto it. ``notes``:
        one line per candidate dropped, with the reason. ``X`` has 0 rows when none is left."""
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        tol = SEED_TOL * (hi - lo)
        rows, notes = [], []
        for k, c in enumerate(candidates):
            try:
                x = self.position(c)
            except ValueError as exc:
                notes.append(f"candidate {k}: {exc}")
                continue
            x = np.where((x < lo) & (x >= lo - tol), lo, np.where((x > hi) & (x <= hi + tol), hi, x))
            out = np.flatnonzero((x < lo) | (x > hi))
            if out.size:
                notes.append(f"candidate {k}: {self.names[out[0]]} = {x[out[0]]:.6g} is outside the bounds "
                             f"[{lo[out[0]]:g}, {hi[out[0]]:g}]")
            elif any(np.array_equal(x, r) for r in rows):
                notes.append(f"candidate {k}: the same position as an earlier one")
            else:
                rows.append(x)
        return (np.array(rows) if rows else np.zeros((0, self.n_dims))), notes

    @property
    def n_dims(self) -> int:
        return len(self.names)

    def __call__(self, X):
        ev = self.evaluate(X)
        return ev.J, ev.feasible

    def _check_X(self, X):
        if X is None:
            return None
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.ndim != 2 or X.shape[1] != self.n_dims:
            raise ValueError(f"X: expected {self.n_dims} columns ({self.names}), got shape {X.shape}")
        return X

    def _apply(self, sim, X, repeat: int = 1) -> None:
        """``base_settings``, then the parameters of ``X`` (each row ``repeat`` times in a row)."""
        apply_settings(sim, self.base_settings)
        col = 0
        for d in self.designs if X is not None else ():
            k = len(d.names)
            d.apply(sim, self.case, np.repeat(X[:, col:col + k], repeat, axis=0), None)
            col += k

    def simulator(self, X) -> Simulator:
        """A Simulator with one scenario per (particle, disturbance), parameters applied;
        ``X = None``: one particle with the case's own settings."""
        X = self._check_X(X)
        n, nd = (1 if X is None else len(X)), len(self.scenarios)
        sim = Simulator(self.system, batch=n * nd, dt=self.dt, record="gens")
        self._apply(sim, X, nd)
        for j, scn in enumerate(self.scenarios):
            sim.add_events(scn.sim_events(self.system.net), scenarios=list(range(j, n * nd, nd)))
        return sim

    def post_damping(self, X, rows=None) -> np.ndarray:
        """Small-signal margins (particles, checked :attr:`post_points`) of the particles ``X``
        (``None``: the case's own settings, one row) at each checked post-disturbance
        equilibrium; only the particles ``rows`` (indices or a boolean mask; default all) are
        linearised, the others are NaN, as is a particle whose residual there exceeds
        :data:`dgenv.smallsignal.EQ_TOL` (1/s)."""
        from ..smallsignal import EQ_TOL, damping_batch

        X = self._check_X(X)
        n = 1 if X is None else len(X)
        points = [p for p in self.post_points if p.checked]
        out = np.full((n, len(points)), np.nan)
        if rows is None:
            rows = np.arange(n)
        else:
            rows = np.asarray(rows)
            rows = np.flatnonzero(rows) if rows.dtype == bool else rows.astype(int)
        if not points or rows.size == 0:
            return out
        for c, p in enumerate(points):
            sim = self._post_simulator(p, int(rows.size))
            self._apply(sim, None if X is None else X[rows])
            sim.x[:] = p.x
            m, resid = damping_batch(sim, freq_band=self.damping_band)
            out[rows, c] = np.where(resid <= EQ_TOL, m, np.nan)
        return out

    def evaluate(self, X) -> Evaluation:
        """Score the particles ``X`` (``None``: the case's own controller settings)."""
        t0 = time.perf_counter()
        sim = self.simulator(X)
        nd = len(self.scenarios)
        n = sim.batch // nd
        t_dist = np.tile([s.t_disturbance or 0.0 for s in self.scenarios], n)
        what = np.full(n * nd, "", dtype=object)
        t_v = np.full(n * nd, np.nan)
        margin = pre = post = None
        if self.min_damping is not None:
            pre = self.damping(sim)
            ok_pre = pre >= self.min_damping                                # NaN fails too
            margin = pre.copy()
            if any(p.checked for p in self.post_points):
                post = self.post_damping(X, ok_pre)
                margin[ok_pre] = np.minimum(pre[ok_pre], np.min(post[ok_pre], axis=1))
            for k in np.flatnonzero(~(margin >= self.min_damping)):
                b = np.arange(k * nd, (k + 1) * nd)
                what[b] = "small-signal damping" if not ok_pre[k] else "small-signal damping after the disturbance"
                t_v[b] = sim.t
                sim.status[b], sim.t_stop[b] = ST_GUIDED, sim.t
        steps = max(1, int(round(self.chunk / self.dt)))
        while sim.t < self.t_end - 1e-9 and np.any(sim.status == ST_OK):
            dur = min(steps, int(round((self.t_end - sim.t) / self.dt))) * self.dt
            tr = sim.advance(dur)
            self._check(sim, tr, t_dist, what, t_v)
        if sim.t > 0.0:
            J = performance_index(sim.trajectory(), self.index, gens=self.index_gens, alpha=self.alpha,
                                  beta=self.beta, reference=self.angle_reference,
                                  speed_reference=self.speed_reference).reshape(n, nd)
        else:                                    # every particle rejected before it ran
            J = np.full((n, nd), np.inf)
        ok = (sim.status == ST_OK).reshape(n, nd)
        feasible = ok.all(axis=1) & np.isfinite(J).all(axis=1)
        Jsum = np.where(feasible, J.sum(axis=1), np.inf)
        what, t_v = what.reshape(n, nd), t_v.reshape(n, nd)
        first = [next((w for w in row if w), "") if not f else "" for row, f in zip(what, feasible)]
        for k in range(n):
            if not feasible[k] and not first[k]:
                first[k] = "simulation stopped (" + sim.status_text(int(np.argmax(~ok[k])) + k * nd) + ")"
        self.calls += 1
        self.last = Evaluation(Jsum, feasible, first, np.nanmin(np.where(np.isnan(t_v), np.inf, t_v), axis=1),
                               time.perf_counter() - t0, margin, pre, post)
        return self.last

    def damping(self, sim) -> np.ndarray:
        """Small-signal margin per particle of ``sim`` (one scenario each: every disturbance
        of a particle starts from the same operating point): the smallest damping ratio of
        its modes (:func:`dgenv.smallsignal.stability_margin`), NaN where the initial point
        is no equilibrium."""
        from ..smallsignal import EQ_TOL, damping_batch

        nd = len(self.scenarios)
        m, resid = damping_batch(sim, np.arange(0, sim.batch, nd), freq_band=self.damping_band)
        return np.where(resid <= EQ_TOL, m, np.nan)

    def _check(self, sim, tr, t_dist, what, t_v):
        """Stop every running scenario whose records in ``tr`` leave a guided constraint."""
        c = self.constraints
        if tr.t.size == 0:
            return
        tau = tr.t[None, :] - t_dist[:, None]
        bad = np.zeros(tr.omega.shape[:2], dtype=bool)
        labels = []
        w = self.watch
        if c.speed is not None:
            lo, hi = c.speed.band(tau)
            dw = speed_deviation(tr, c.speed_reference)[:, :, w]
            labels.append(("speed", (dw < lo[..., None]).any(2) | (dw > hi[..., None]).any(2)))
        if c.voltage is not None:
            lo, hi = c.voltage.band(tau)
            v = tr.vt[:, :, w]
            labels.append(("terminal voltage", (v < lo[..., None]).any(2) | (v > hi[..., None]).any(2)))
        if c.angle_deg is not None:
            ang = np.degrees(self._angles(tr))[:, :, w]
            labels.append(("rotor angle", (ang < c.angle_deg[0]).any(2) | (ang > c.angle_deg[1]).any(2)))
        if c.pe_pu is not None:
            p = tr.pe[:, :, w] / self._ratings()[w]
            labels.append(("real power", (p < c.pe_pu[0]).any(2) | (p > c.pe_pu[1]).any(2)))
        for name, mask in labels:
            bad |= mask
        running = sim.status == ST_OK
        hit = running & bad.any(axis=1)
        for b in np.flatnonzero(hit):
            k = int(np.argmax(bad[b]))
            what[b] = next(name for name, mask in labels if mask[b, k])
            t_v[b] = tr.t[k]
            sim.status[b] = ST_GUIDED
            sim.t_stop[b] = tr.t[k]

    def _angles(self, tr):
        ref = self.constraints.angle_reference
        d = tr.delta
        if ref == "auto":
            ref = "frame" if len(self.system.infinite_bus) else "coi"
        if ref == "frame":
            return d
        if ref == "coi":
            sync = self.system.sync_slots
            m = self.system.mach[sync, 0]
            return d - ((d[:, :, sync] * m).sum(axis=2, keepdims=True) / m.sum())
        return d - d[:, :, [tr.gen(ref)]]

    def _ratings(self):
        """Machine ratings in pu of the system base (Sn / mva), per slot."""
        if not hasattr(self, "_rating_cache"):
            sn = {}
            for m in models.by_family("mach"):
                for r in self.case.records(m):
                    sn[r["idx"]] = r.get("Sn", self.case.mva)
            self._rating_cache = np.array([sn.get(g, self.case.mva) / self.case.mva for g in self.system.gen_ids])
        return self._rating_cache


@dataclass
class DesignResult:
    """A GPSO design: best parameters, their controller settings, J and the run's record."""

    case: str
    names: list
    x: list
    J: float
    feasible: bool
    settings: dict
    index: str
    scenarios: list
    constraints: dict
    pso: dict
    baseline: dict
    wall_s: float

    def to_dict(self) -> dict:
        return {"format": "dgenv-design", "schema_version": SCHEMA_VERSION, "case": self.case,
                "names": self.names, "x": self.x, "J": self.J, "feasible": self.feasible,
                "settings": self.settings, "index": self.index, "scenarios": self.scenarios,
                "constraints": self.constraints, "pso": self.pso, "baseline": self.baseline, "wall_s": self.wall_s}

    def save(self, path) -> None:
        """Write the design as JSON atomically (temporary file, then rename)."""
        with atomic_open(path) as fh:
            json.dump(self.to_dict(), fh, indent=1, allow_nan=False)


def settings_of(problem: GPSOProblem, x) -> dict:
    """``{model: {idx: {field: value}}}`` controller settings of parameter vector ``x``."""
    x = np.asarray(x, dtype=float)[None, :]
    out, col = {}, 0
    for d in problem.designs:
        k = len(d.names)
        model = "IEEEST" if isinstance(d, PSSDesign) else "LFPI"
        idx = _controller_of(problem.case, model, d.gen)
        vals = {f: float(v[0]) for f, v in d.fields(x[:, col:col + k]).items()}
        if model == "IEEEST":
            vals["u"] = 1.0
        out.setdefault(model, {})[idx] = vals
        col += k
    return out


def load_design(path) -> dict:
    """Read a design file written by :meth:`DesignResult.save` (checks format and version).
    ``ValueError`` names a missing file, one that is not JSON or not a JSON object, and a bad
    format, version or ``settings`` field."""
    if not os.path.isfile(path):
        raise ValueError(f"--design: {path} does not exist (a design JSON file written by dgenv design)")
    try:
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"--design: {path} is not JSON ({exc})") from None
    if not isinstance(d, dict):
        raise ValueError(f"--design: {path} is not a dgenv design file (it holds a JSON {type(d).__name__})")
    if d.get("format") != "dgenv-design":
        raise ValueError(f"{path}: not a dgenv design file (format = {d.get('format')!r})")
    if d.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(f"{path}: schema_version {d.get('schema_version')!r}, this dgenv reads {SCHEMA_VERSION}")
    if not isinstance(d.get("settings"), dict):
        raise ValueError(f"{path}: field 'settings' missing or not an object")
    return d


def apply_settings(sim, settings: dict, scenarios=None) -> None:
    """Apply ``{model: {idx: {field: value}}}`` (a design's ``settings``) to ``sim``."""
    for model, per in settings.items():
        for idx, fields in per.items():
            for f, v in fields.items():
                sim.set_param(model, idx, f, v, scenarios)


def _initial_positions(problem: GPSOProblem, initial) -> tuple:
    """``(X or None, record)`` of :func:`design`'s ``initial`` argument."""
    if initial is None:
        return None, None
    if isinstance(initial, str):
        if initial != INITIAL_IN_FORCE:
            raise ValueError(f"initial: expected None, {INITIAL_IN_FORCE!r} or positions (k, {problem.n_dims}), "
                             f"got {initial!r}")
        X, notes = problem.seed_positions([None])
        what = "the settings in force" + (" (base_settings over the case's own)" if problem.base_settings
                                          else " (the case's own)")
    else:
        try:
            X, notes, what = np.atleast_2d(np.asarray(initial, dtype=float)), [], "given positions"
        except (TypeError, ValueError) as exc:
            raise ValueError(f"initial: not an array of numbers ({exc})") from None
    rec = {"what": what, "x": [[float(v) for v in row] for row in X], "dropped": notes}
    return (X if len(X) else None), rec


def design(problem: GPSOProblem, *, variant: str = "modern", n_particles: int = 50, max_iter: int = 50,
           stall_iter: int = 10, seed: int = 0, progress: bool = False, initial=None) -> DesignResult:
    """Run GPSO on ``problem`` and return the design (also scores the case's own settings).

    ``initial``: None (a uniformly drawn swarm), ``"in-force"`` (particle 0 starts at the
    settings in force, :meth:`GPSOProblem.position`: ``base_settings`` over the case's own; not
    seeded when the design cannot express them inside its bounds) or positions (k, n_dims) in
    the units of ``problem.bounds`` (:func:`dgenv.baselines.pso.pso`'s ``initial``). What was
    seeded is recorded in the result's ``pso["initial"]``.
    """
    t0 = time.perf_counter()
    X0, seeded = _initial_positions(problem, initial)
    res = pso(problem, problem.bounds, variant=variant, n_particles=n_particles, max_iter=max_iter,
              stall_iter=stall_iter, seed=seed, progress=progress, initial=X0)
    ev = problem.evaluate(None)
    damp = lambda e: None if e is None or e.damping is None or not np.isfinite(e.damping[0]) \
        else float(e.damping[0])  # noqa: E731
    post = lambda e: None if e is None or e.damping_post is None \
        else [float(v) if np.isfinite(v) else None for v in e.damping_post[0]]  # noqa: E731
    baseline = {"what": "the case's own controller settings" + (" (with base_settings)" if problem.base_settings
                                                                 else ""),
                "J": float(ev.J[0]) if ev.feasible[0] else None,
                "feasible": bool(ev.feasible[0]), "violation": ev.violation[0], "damping": damp(ev)}
    if problem.post_points:
        baseline["damping_post"] = post(ev)
    best = res.x if res.x is not None else np.full(problem.n_dims, np.nan)
    ev = problem.evaluate(best[None, :]) if res.x is not None else None
    check = {} if problem.min_damping is None else {
        "min_damping": problem.min_damping, "best_damping": damp(ev),
        "damping_band": [problem.damping_band[0], problem.damping_band[1] if math.isfinite(problem.damping_band[1])
                         else None]}
    if problem.post_points:
        check.update(post_disturbance=[p.to_dict() for p in problem.post_points], best_damping_post=post(ev))
    record = res.to_dict()
    if seeded is not None:
        record["initial"] = seeded
    return DesignResult(
        case=problem.case.name, names=problem.names, x=[float(v) for v in best],
        J=float(res.f) if res.feasible else None,
        feasible=bool(res.feasible), settings=settings_of(problem, best) if res.x is not None else {},
        index=problem.index, scenarios=[s.to_dict() for s in problem.scenarios],
        constraints={**problem.constraints.to_dict(), **check,
                     "best_violation": ev.violation[0] if ev else "none feasible"},
        pso=record, baseline=baseline, wall_s=time.perf_counter() - t0)
