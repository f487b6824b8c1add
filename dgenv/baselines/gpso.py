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
  index over the short design run and the envelopes do not see; docs/gpso.md);
- :func:`design`: runs PSO on a problem and returns a :class:`DesignResult` (settings, J, the
  constraint record, convergence history), written as JSON by :meth:`DesignResult.save`.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..atomic import atomic_open
from ..metrics import INDICES, performance_index, speed_deviation
from ..scenarios import Scenario, system_for
from ..sim.engine import Simulator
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


def _controller_of(case, model: str, gen) -> str:
    """idx of the ``model`` record (IEEEST or LFPI) acting on machine ``gen``."""
    if model == "IEEEST":
        exciters = {r["idx"]: r["syn"] for m in ("SEXS", "EXST1") for r in case.records(m)}
        for r in case.records("IEEEST"):
            if exciters.get(r["avr"]) == gen:
                return r["idx"]
    elif model == "LFPI":
        turbines = {r["idx"]: r["syn"] for m in ("ROWEN", "GAST") for r in case.records(m)}
        for r in case.records("LFPI"):
            if turbines.get(r["gov"]) == gen:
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
    infinite bus, else the centre of angle; the issue's default is +-200 degrees; section 3.4.5
    uses -50..150 relative to machine 1; with ``"auto"`` an island cut off from the infinite bus
    drifts in the network frame, so pass ``"coi"`` for disturbances that island DGs); ``pe_pu``: ``(lo, hi)`` on the real power in pu of the
    machine's own rating (default -1.5..3: the first swing after a 150 ms fault on the feeder
    reaches about 2x rating and is normal; beyond 3x a pole slip is under way); ``gens``:
    machines watched (default: those being designed); ``speed_reference``: what the speed
    envelope is measured from (:func:`dgenv.metrics.speed_deviation`: ``"nominal"`` or
    ``"coi"`` for a system without frequency control).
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
    damping: np.ndarray = None      # per particle: small-signal margin (with ``min_damping``), else None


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
    """

    def __init__(self, scenarios, designs, *, index: str = "eq4.1", alpha: float = 1.0, beta: float = 1.0,
                 index_gens=None, constraints: GuidedConstraints = None, t_end: float = 5.0, chunk: float = 0.05,
                 dt: float = None, system=None, speed_reference: str = "nominal", angle_reference="auto",
                 base_settings: dict = None, min_damping: float = None, damping_band=(0.0, math.inf)):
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
        self.calls = 0
        self.last = None

    @property
    def n_dims(self) -> int:
        return len(self.names)

    def __call__(self, X):
        ev = self.evaluate(X)
        return ev.J, ev.feasible

    def simulator(self, X) -> Simulator:
        """A Simulator with one scenario per (particle, disturbance), parameters applied;
        ``X = None``: one particle with the case's own settings."""
        if X is not None:
            X = np.atleast_2d(np.asarray(X, dtype=float))
            if X.ndim != 2 or X.shape[1] != self.n_dims:
                raise ValueError(f"X: expected {self.n_dims} columns ({self.names}), got shape {X.shape}")
        n, nd = (1 if X is None else len(X)), len(self.scenarios)
        sim = Simulator(self.system, batch=n * nd, dt=self.dt, record="gens")
        apply_settings(sim, self.base_settings)
        col = 0
        for d in self.designs if X is not None else ():
            k = len(d.names)
            d.apply(sim, self.case, np.repeat(X[:, col:col + k], nd, axis=0), None)
            col += k
        for j, scn in enumerate(self.scenarios):
            sim.add_events(scn.sim_events(self.system.net), scenarios=list(range(j, n * nd, nd)))
        return sim

    def evaluate(self, X) -> Evaluation:
        """Score the particles ``X`` (``None``: the case's own controller settings)."""
        t0 = time.perf_counter()
        sim = self.simulator(X)
        nd = len(self.scenarios)
        n = sim.batch // nd
        t_dist = np.tile([s.t_disturbance or 0.0 for s in self.scenarios], n)
        what = np.full(n * nd, "", dtype=object)
        t_v = np.full(n * nd, np.nan)
        margin = None
        if self.min_damping is not None:
            margin = self.damping(sim)
            for k in np.flatnonzero(~(margin >= self.min_damping)):       # NaN fails too
                b = np.arange(k * nd, (k + 1) * nd)
                what[b], t_v[b] = "small-signal damping", sim.t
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
                               time.perf_counter() - t0, margin)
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
            for m in ("GENROU", "GENCLS", "Motor3", "SOFC"):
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
    """Read a design file written by :meth:`DesignResult.save` (checks format and version)."""
    with open(path) as fh:
        d = json.load(fh)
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


def design(problem: GPSOProblem, *, variant: str = "modern", n_particles: int = 50, max_iter: int = 50,
           stall_iter: int = 10, seed: int = 0, progress: bool = False) -> DesignResult:
    """Run GPSO on ``problem`` and return the design (also scores the case's own settings)."""
    t0 = time.perf_counter()
    res = pso(problem, problem.bounds, variant=variant, n_particles=n_particles, max_iter=max_iter,
              stall_iter=stall_iter, seed=seed, progress=progress)
    ev = problem.evaluate(None)
    damp = lambda e: None if e is None or e.damping is None or not np.isfinite(e.damping[0]) \
        else float(e.damping[0])  # noqa: E731
    baseline = {"what": "the case's own controller settings" + (" (with base_settings)" if problem.base_settings
                                                                 else ""),
                "J": float(ev.J[0]) if ev.feasible[0] else None,
                "feasible": bool(ev.feasible[0]), "violation": ev.violation[0], "damping": damp(ev)}
    best = res.x if res.x is not None else np.full(problem.n_dims, np.nan)
    ev = problem.evaluate(best[None, :]) if res.x is not None else None
    check = {} if problem.min_damping is None else {
        "min_damping": problem.min_damping, "best_damping": damp(ev),
        "damping_band": [problem.damping_band[0], problem.damping_band[1] if math.isfinite(problem.damping_band[1])
                         else None]}
    return DesignResult(
        case=problem.case.name, names=problem.names, x=[float(v) for v in best], J=float(res.f) if res.feasible else None,
        feasible=bool(res.feasible), settings=settings_of(problem, best) if res.x is not None else {},
        index=problem.index, scenarios=[s.to_dict() for s in problem.scenarios],
        constraints={**problem.constraints.to_dict(), **check,
                     "best_violation": ev.violation[0] if ev else "none feasible"},
        pso=res.to_dict(), baseline=baseline, wall_s=time.perf_counter() - t0)
