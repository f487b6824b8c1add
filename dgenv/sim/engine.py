"""Batched, incremental simulation of one case: :class:`Simulator`.

One ``Simulator`` holds ``batch`` scenarios of the same case. Scenarios may differ in their
events (faults, switching, load steps, generator trips), in controller parameters
(:meth:`Simulator.set_param`) and in generator connection (:meth:`Simulator.set_online`).
:meth:`Simulator.advance` integrates all of them by a given duration in one compiled call;
calls can be interleaved with parameter and connection changes, which is how the
environments step it. :meth:`Simulator.run` is ``advance`` to a final time. For callers that
step indefinitely: ``advance(..., keep=False)`` (no history), :meth:`Simulator.reset` and
:meth:`Simulator.park` (reuse and idle slots), ``Simulator(parallel=False)`` (the kernel in the
calling thread, :func:`run_serial`).

Time grid: fixed step ``dt``; events land on their exact times (the step is split there);
records are taken every ``record_every`` steps. At an event instant the record shows the state
after the event (right-continuous algebraic variables).

Default step (:func:`choose_step`): the largest of 5, 4, 2.5, 2, 1 and 0.5 ms (all divide the
environments' 20 ms control interval) with ``dt <= 2 T_min`` for the smallest time constant
``T_min`` of the case's models, the machines' short-circuit transient and subtransient
constants included (so ``|h*lambda| <= 2`` on the fastest decoupled mode, inside RK4's
stability bound of 2.78, even when a fault at the terminals makes it that fast), and ``dt * |lambda|max <= 2`` for the
fastest eigenvalue of the linearisation at the initial point (RK4's stability bound is 2.78).
A step given by the caller (``Simulator(dt=...)``) is refused above :func:`step_limit`, the
RK4 stability limit of the case's fastest mode (``2.785 T`` for a time constant ``T``; the
stability region's edge for an eigenvalue). The LFPI anti-windup rate ``kw`` (858 1/s on
``ieee37_3mt``) sets no bound: the kernel integrates that state exponentially
(``dgenv/sim/models/lfpi.py``). Measured on ``ieee37_3mt`` without prime movers: 5 ms gives a
largest rotor-angle error of 0.08 degrees against a 0.125 ms reference, against 2.6 degrees for
ANDES at its default 33 ms step (``dgenv bench``).
"""

from __future__ import annotations

import bisect
import os
from typing import Iterable

import numba
import numpy as np

from . import layout as L, tiers
from .jit import jit
from .kernel import ST_GUIDED, ST_NONFINITE, ST_OK, ST_OVERSPEED, work_arrays
from .kernels import for_system
from .models import REGISTRY
from .system import DynamicSystem
from .trajectory import RecordLog, Trajectory, record_arrays

ST_PARKED = -1   # set by Simulator.park: not integrated until Simulator.reset (the kernel skips status != 0)
STATUS_TEXT = {ST_OK: "ok", ST_NONFINITE: "diverged (non-finite state)",
               ST_OVERSPEED: "stopped: rotor speed outside the model's range",
               ST_GUIDED: "stopped: guided constraint violated",
               ST_PARKED: "parked (not integrated until reset)"}
RECORD_MODES = ("all", "gens", "none")
STEP_CANDIDATES = (0.005, 0.004, 0.0025, 0.002, 0.001, 0.0005)


def available_memory() -> int:
    """Memory (bytes) available to a new allocation: ``MemAvailable`` of ``/proc/meminfo``, else
    the physical memory (``os.sysconf``), else unbounded."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def _time_of(timed_action):
    return timed_action[0]


@jit
def _reset_rows(b, pt, x, x0, mach, mach0, exc, exc0, pss, pss0, gov, gov0, status, t_stop, j_speed, iinj, nw,
                cur, k0):
    """:meth:`Simulator.reset` of the scenarios ``b`` in one compiled pass: states and parameter
    rows back to those of operating point ``pt[i]`` (``x0[pt[i]]`` ...), status and stop time
    cleared, ``j_speed`` zeroed, the network scratch invalidated (the ZIP solution starts
    afresh), network condition ``k0[pt[i]]`` (that point's initial condition)."""
    for i in range(b.shape[0]):
        r = b[i]
        p = pt[i]
        _copy_rows(x[r], x0[p])
        _copy_rows(mach[r], mach0[p])
        _copy_rows(exc[r], exc0[p])
        _copy_rows(pss[r], pss0[p])
        _copy_rows(gov[r], gov0[p])
        status[r] = ST_OK
        t_stop[r] = np.nan
        j_speed[r, :] = 0.0
        iinj[r, :] = 0.0
        nw[r, :, :] = 0.0
        cur[r] = k0[p]


@jit(inline="always")
def _copy_rows(dst, src):
    """``dst[:, :] = src`` as plain loops (a broadcasting assignment compiles numba's shape-error
    machinery, seconds of a cold start)."""
    for g in range(dst.shape[0]):
        for k in range(dst.shape[1]):
            dst[g, k] = src[g, k]


RK4_REAL_BOUND = 2.785   # RK4 is stable for a real eigenvalue lambda < 0 while h*|lambda| <= 2.785


def _rk4_ray_bound(angle: float) -> float:
    """Largest ``r`` with ``|R(r e^{i angle})| <= 1`` for RK4's stability function ``R``.

    ``angle`` (rad, in [pi/2, pi]) is the direction of a left-half-plane eigenvalue; the bound
    runs from 2.62 (near 125 degrees) to 2.95 (near 100 degrees), 2.785 on the real axis.
    """
    d = np.exp(1j * angle)
    r = np.linspace(0.0, 3.2, 3201)[1:]
    z = r * d
    bad = np.abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) > 1 + 1e-12
    return float(r[np.argmax(bad)]) if bad.any() else 3.2


def _linear_modes(system):
    """Eigenvalues (1/s) and eigenvectors of the linearisation at the initial point."""
    z, vc, _, _, gon, zscale = system.reduce(system.initial_condition())
    args = (system.mach, system.exc, system.pss, system.gov, z, vc, gon, system.zip_si,
            system.zip_sp, zscale, system.zip_vmin)
    x0 = system.x0.copy()
    n = x0.size
    jac = np.zeros((n, n))
    kern = for_system(system)
    for k in range(n):
        h = 1e-6 * max(1.0, abs(x0.flat[k]))
        xp, xm = x0.copy(), x0.copy()
        xp.flat[k] += h
        xm.flat[k] -= h
        jac[:, k] = (kern.derivatives_at(xp, *args) - kern.derivatives_at(xm, *args)).ravel() / (2 * h)
    return np.linalg.eig(jac)


def _fastest_rate(system) -> float:
    """Largest eigenvalue magnitude (1/s) of the linearisation at the initial point."""
    return float(np.abs(_linear_modes(system)[0]).max())


def _family_arrays(holder) -> dict:
    """``{family: parameter array}`` of a system or simulator."""
    return {"mach": holder.mach, "exc": holder.exc, "pss": holder.pss, "gov": holder.gov}


def _time_constants(system) -> list:
    """``(T, label)`` for every positive model time constant (s) that bounds the step, as the
    models declare them (``ModelSpec.lags`` and ``ModelSpec.time_constants``): the machines'
    open- and short-circuit transient and subtransient constants, exciter, stabiliser and
    governor lags (see the module docstring). In registration order, slots in order."""
    ids = system.gen_ids
    arrays = _family_arrays(system)
    slots = {}
    for (model, _), g in system.slot_of.items():
        slots.setdefault(model, []).append(g)
    out = []
    for spec in REGISTRY.values():
        if spec.name not in slots or not (spec.lags or spec.time_constants):
            continue
        for g in sorted(slots[spec.name]):
            row = arrays[spec.family][g]
            pairs = [(f, row[spec.columns[f]]) for f in spec.lags]
            if spec.time_constants is not None:
                pairs += spec.time_constants(row)
            out.extend((float(t), f"{spec.name} {name} of {ids[g]}") for name, t in pairs if t > 0)
    return out


LAG_FIELDS = {s.name: s.lags for s in REGISTRY.values() if s.lags}
"""The settable lag time constants of each model (``ModelSpec.lags``) whose decoupled mode
``-1/T`` bounds the step (:func:`_time_constants`); :meth:`Simulator.set_param` checks a new
value of one against the step in use."""


def step_limit(system) -> tuple:
    """RK4 stability limit of the step for ``system``: ``(h_max, mode)``.

    ``h_max`` (s) is the smallest of ``2.785 T`` over the model time constants ``T`` (the
    decoupled mode ``-1/T``, short-circuit constants included: a fault at the terminals makes
    them that fast) and, over the eigenvalues ``lambda`` of the linearisation at the initial
    point, the step at which ``h lambda`` leaves RK4's stability region (a mode on or right of
    the imaginary axis is held to the axis's bound, ``|h lambda| <= 2.83``). ``mode`` names what
    sets it (a model time constant, or an eigenvalue and the state that dominates it). A step
    above ``h_max`` makes that mode grow instead of decay. Computed once per system.
    """
    cached = getattr(system, "_step_limit", None)
    if cached is not None:
        return cached
    best = (np.inf, "no mode")
    for t, label in _time_constants(system):
        if RK4_REAL_BOUND * t < best[0]:
            best = (RK4_REAL_BOUND * t, f"{label} = {t:.4g} s")
    lam, vec = _linear_modes(system)
    scale = max(1.0, float(np.abs(lam).max()))
    for k in np.flatnonzero(np.abs(lam) > 1e-6 * scale):
        # a mode on (or, numerically, just right of) the imaginary axis is held to the axis's bound
        h = _rk4_ray_bound(float(np.clip(abs(np.angle(lam[k])), np.pi / 2, np.pi))) / abs(lam[k])
        if h < best[0] * (1 - 1e-3):          # a time constant's name is clearer: it wins ties
            g, s = divmod(int(np.argmax(np.abs(vec[:, k]))), L.NSTATE)
            best = (h, f"eigenvalue {lam[k].real:.4g}{lam[k].imag:+.4g}j 1/s of the linearisation at the "
                       f"initial point (dominant state {system.gen_ids[g]}.{L.STATE_NAMES[s]})")
    system._step_limit = best
    return best


def choose_step(system) -> float:
    """Default integration step for ``system`` (see the module docstring)."""
    t_all = [t for t, _ in _time_constants(system)]
    t_min = min(t_all) if t_all else 1.0
    rate = _fastest_rate(system)
    for h in STEP_CANDIDATES:
        if h <= 2.0 * t_min + 1e-12 and h * rate <= 2.0:
            return h
    return STEP_CANDIDATES[-1]


def initial_outputs(system: DynamicSystem) -> tuple:
    """``(vt, omega, pe, qe)`` of every machine slot at the system's initial point, pu, shape
    ``(ng,)`` each: what a :class:`Simulator` of ``system`` records at t = 0."""
    z, vc, zo, vco, gon, zscale = system.reduce(system.initial_condition())
    rec = [np.zeros((1, system.ng)) for _ in range(5)]
    for_system(system).record_point(system.x0, system.mach, system.exc, system.pss, system.gov, z, vc, gon,
                                    system.zip_si, system.zip_sp, zscale, system.zip_vmin, zo, vco, *rec,
                                    np.zeros((1, 0), dtype=np.complex128))
    _, omega, vt, pe, qe = (r[0] for r in rec)
    return vt, omega, pe, qe


def _structure_difference(a: DynamicSystem, b: DynamicSystem):
    """The first difference in structure between two systems (what a Simulator's scenarios must
    share: buses, lines, machines and their models, controllers, injection buses and the load
    model's threshold), as a phrase; None when ``b`` is an operating point of ``a``'s case."""
    checks = (("bus ids", list(a.net.bus_ids), list(b.net.bus_ids)),
              ("line ids", list(a.net.line_ids), list(b.net.line_ids)),
              ("machines", list(a.gen_ids), list(b.gen_ids)),
              ("controllers", sorted(a.slot_of, key=repr), sorted(b.slot_of, key=repr)),
              ("infinite buses", a.infinite_bus.tolist(), b.infinite_bus.tolist()),
              ("ZIP-load buses", a.zip_bus.tolist(), b.zip_bus.tolist()),
              ("load model vmin", float(a.zip_vmin), float(b.zip_vmin)),
              ("machine models", a.mach[:, L.M_KIND].tolist(), b.mach[:, L.M_KIND].tolist()),
              ("exciter models", a.exc[:, L.E_TYPE].tolist(), b.exc[:, L.E_TYPE].tolist()),
              ("governor models", a.gov[:, L.G_TYPE].tolist(), b.gov[:, L.G_TYPE].tolist()))
    for what, x, y in checks:
        if x != y:
            return f"its {what} differ"
    return None


class _threads:
    """numba's thread count set to ``n`` inside the block and restored after it (``n`` None or 1:
    unchanged; a serial kernel does not use the pool)."""

    def __init__(self, n):
        self.n = n if n is not None and n > 1 else None

    def __enter__(self):
        # asked only for a pooled call: asking starts numba's thread pool
        self.prev = numba.get_num_threads() if self.n is not None else None
        if self.prev != self.n:
            numba.set_num_threads(self.n)

    def __exit__(self, *exc):
        if self.prev != self.n:
            numba.set_num_threads(self.prev)


class Simulator:
    """Batched transient-stability simulation of one case.

    Parameters
    ----------
    case : Case or DynamicSystem
        A validated case (``dgenv.cases.load_case``) or a prepared system.
    batch : int
        Number of scenarios ``B``.
    dt : float or None
        Integration step, s; None chooses it from the models' time constants (``choose_step``).
    record : {"all", "gens", "none"}
        ``all``: machine quantities and every bus voltage; ``gens``: machines only.
    record_every : int
        Record every this many steps.
    omega_limit : float
        A scenario whose rotor speed leaves ``1 +- omega_limit`` pu is stopped and flagged.
    parallel : bool
        True: scenarios run on numba's thread pool (``kernel.run_batch``); False: one after the
        other in the calling thread (``run_serial``; same results, less overhead per call). A
        single scenario (``batch=1``) always runs in the calling thread.
    num_threads : int or None
        Threads of the thread-pool kernel, at most ``numba.config.NUMBA_NUM_THREADS`` (the
        cores numba found); None: numba's current count (every core, unless the process chose
        fewer with ``numba.set_num_threads``). Set for each call and restored after it; 1 runs
        in the calling thread. The results do not depend on it (``tests/test_engine.py``).
    """

    def __init__(self, case, batch: int = 1, dt=None, record: str = "all",
                 record_every: int = 1, omega_limit: float = 0.5, parallel: bool = True,
                 num_threads: int | None = None):
        self.system = case if isinstance(case, DynamicSystem) else DynamicSystem(case)
        sys_ = self.system
        if dt is None:
            dt = choose_step(sys_)
        if not isinstance(batch, int) or batch < 1:
            raise ValueError(f"batch: must be a positive integer, got {batch!r}")
        if not (isinstance(dt, (int, float)) and 0 < dt <= 0.05):
            raise ValueError(f"dt: must be in (0, 0.05] s, got {dt!r}")
        h_max, mode = step_limit(sys_)
        if dt > h_max:
            raise ValueError(f"dt: {dt:g} s is above the integrator's (RK4) stability limit {h_max:.4g} s "
                             f"for case {sys_.case.name}, set by its fastest mode: {mode}")
        if record not in RECORD_MODES:
            raise ValueError(f"record: must be one of {RECORD_MODES}, got {record!r}")
        if not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every: must be a positive integer, got {record_every!r}")
        self.batch, self.dt, self.record, self.record_every = batch, float(dt), record, record_every
        self.omega_limit = float(omega_limit)
        top = numba.config.NUMBA_NUM_THREADS
        if num_threads is not None and not (isinstance(num_threads, int) and 1 <= num_threads <= top):
            raise ValueError(f"num_threads: must be None or an integer in [1, {top}] (numba's threads), "
                             f"got {num_threads!r}")
        self._kernel = for_system(sys_)      # compiled for the models of this case (dgenv.sim.kernels)
        # one scenario runs in the calling thread whatever ``parallel`` says: a pool has nothing to share
        pooled = parallel and batch > 1 and num_threads != 1
        self._run = self._kernel.run_batch if pooled else self._kernel.run_serial
        self.num_threads = num_threads if pooled else 1
        rep = lambda a: np.repeat(a[None], batch, axis=0).copy()  # noqa: E731
        self.mach, self.exc, self.pss, self.gov = rep(sys_.mach), rep(sys_.exc), rep(sys_.pss), rep(sys_.gov)
        self.x = rep(sys_.x0)
        self._step = 0
        self.status = np.zeros(batch, dtype=np.int64)
        self.t_stop = np.full(batch, np.nan)
        self.j_speed = np.zeros((batch, sys_.ng))
        self._work = work_arrays(batch, sys_.ng, sys_.zip_si.shape[0])    # kept between advance calls
        self._pool_index = {}
        self._pool = []
        self._pool_store = None        # the pool's arrays, stacked with spare rows (see _pool_id)
        self._pool_conds = []          # condition of each pool entry
        self._trans = {}               # (pool id, action) -> pool id after the action
        self._validated = set()        # (pool id, action sequence) pairs add_events has checked
        self._stacked = None
        self._systems = [sys_]         # the operating points (add_point); point 0 is ``system``
        self._point = np.zeros(batch, dtype=np.int64)  # each scenario's operating point
        self._pool_point = []          # operating point of each pool entry
        c0 = sys_.initial_condition()
        self._cond0 = [c0]             # initial condition of each point
        self._k0 = np.array([self._pool_id(c0, 0)], dtype=np.int64)   # its pool id
        self._point_rows = self._stack_points()
        self._cond = [c0] * batch
        self._cur = np.full(batch, self._k0[0], dtype=np.int64)
        self._cond_k = [int(self._cur[0])] * batch     # pool id of self._cond[b]
        self._pending = [[] for _ in range(batch)]
        self._log = self._new_log()
        self._last = None
        self._no_switch = None
        self._record_now()

    @property
    def t(self) -> float:
        """Simulated time, s (an integer number of steps)."""
        return self._step * self.dt

    @property
    def point(self) -> np.ndarray:
        """The operating point of each scenario (indices of :meth:`add_point`; 0: ``system``), a copy."""
        return self._point.copy()

    # ---------------- operating points ----------------
    def add_point(self, system: DynamicSystem) -> int:
        """Register another operating point of the same case; return its index.

        ``system``: a :class:`DynamicSystem` with the buses, lines, machines, controllers and
        ZIP-load buses of :attr:`system` (the same case at another loading, dispatch or source
        impedance, as ``dgenv.scenarios.system_for`` builds it) whose fastest mode the step
        ``dt`` integrates stably. ``reset(scenarios, point=k)`` starts scenarios from point
        ``k``'s initial state, parameters and network; one :meth:`advance` integrates the
        scenarios of every point together (each with its own point's network matrices and load
        constants), with the results each would give in a Simulator of its own point.
        """
        if not isinstance(system, DynamicSystem):
            raise TypeError(f"add_point: expected a DynamicSystem, got {type(system).__name__}")
        diff = _structure_difference(self.system, system)
        if diff is not None:
            raise ValueError(f"add_point: {system.case.name} is not an operating point of "
                             f"{self.system.case.name}: {diff}")
        h_max, mode = step_limit(system)
        if self.dt > h_max:
            raise ValueError(f"add_point: dt = {self.dt:g} s is above the integrator's (RK4) stability limit "
                             f"{h_max:.4g} s at this operating point, set by its fastest mode: {mode}")
        k = len(self._systems)
        self._systems.append(system)
        c0 = system.initial_condition()
        self._cond0.append(c0)
        self._k0 = np.append(self._k0, self._pool_id(c0, k))
        self._point_rows = self._stack_points()
        return k

    def _stack_points(self) -> tuple:
        """``(x0, mach, exc, pss, gov)`` of every operating point, stacked ``(P, ng, ...)``."""
        return tuple(np.stack([getattr(s_, name) for s_ in self._systems])
                     for name in ("x0", "mach", "exc", "pss", "gov"))

    # ---------------- configuration ----------------
    def _scenarios(self, scenarios) -> np.ndarray:
        if scenarios is None:
            return np.arange(self.batch)
        if isinstance(scenarios, np.ndarray) and scenarios.dtype == np.int64 and scenarios.ndim == 1:
            idx = scenarios
        else:
            idx = np.atleast_1d(np.asarray(scenarios, dtype=np.int64))
        if idx.size:
            self._check_range(idx.tolist() if idx.size <= 16 else (int(idx.min()), int(idx.max())))   # small: no ufunc
        return idx

    def _scenario_list(self, scenarios) -> list:
        """:meth:`_scenarios` as a Python list (for loops; a list of ints is checked as it is)."""
        if isinstance(scenarios, list) and all(type(b) is int for b in scenarios):
            if scenarios:
                self._check_range(scenarios)
            return scenarios
        return self._scenarios(scenarios).tolist()

    def _check_range(self, vals) -> None:
        if min(vals) < 0 or max(vals) >= self.batch:
            raise IndexError(f"scenario index out of range [0, {self.batch})")

    def add_events(self, events: Iterable, scenarios=None) -> None:
        """Schedule events (``dgenv.sim.events``) for the given scenarios (default: all)."""
        acts = []
        for ev in events:
            for t, action in ev.actions():
                if t < self.t - 1e-12:
                    raise ValueError(f"{type(ev).__name__} at t={t} s is in the past (now t={self.t} s)")
                acts.append((float(t), action))
        acts.sort(key=_time_of)
        self._queue(acts, scenarios)

    def add_actions(self, actions: list, scenarios=None, t0: float = 0.0) -> None:
        """Schedule event actions ``[(t, action), ...]`` (what the events' ``actions()`` give,
        sorted by time) at times ``t0 + t`` s, for the given scenarios (default: all).

        The fast path for a caller that replays the same event list many times (an environment
        starting episodes at simulator time ``t0``): no event objects, one pass over the list.
        """
        if not actions:
            return
        if t0 + actions[0][0] < self.t - 1e-12:
            raise ValueError(f"add_actions: the first action at t={t0 + actions[0][0]} s is in the past "
                             f"(now t={self.t} s)")
        prev = -np.inf
        for t, _ in actions:
            if not t >= prev:
                raise ValueError("add_actions: actions must be sorted by time")
            prev = t
        self._queue([(t0 + t, a) for t, a in actions] if t0 else list(actions), scenarios)

    def _queue(self, acts: list, scenarios) -> None:
        """Add time-sorted ``(t, action)`` pairs to the pending lists of ``scenarios``, after
        checking (once per starting condition and sequence) that every action applies."""
        if not acts:
            return
        targets = self._scenario_list(scenarios)
        if not targets:
            return
        key = (self._cond_k[targets[0]], tuple([a for _, a in acts]))
        if key not in self._validated:           # validates ids before anything is written
            probe = key[0]
            for action in key[1]:
                probe = self._transition(probe, action)
            self._validated.add(key)
        pending = self._pending                  # one list object per scenario: extended in place
        t_first = acts[0][0]
        single = acts[0] if len(acts) == 1 else None
        for b in targets:
            pend = pending[b]
            if not pend or pend[-1][0] <= t_first:
                pend.extend(acts)
            elif single is not None:
                bisect.insort(pend, single, key=_time_of)     # after any action at the same time
            else:
                pend.extend(acts)
                pend.sort(key=_time_of)                       # stable: earlier-queued first at ties

    def set_param(self, model: str, idx, field: str, values, scenarios=None) -> None:
        """Set a controller parameter (``IEEEST.KS``, ``LFPI.kp``, ``SEXS.K`` ...) per scenario."""
        spec = REGISTRY.get(model)
        if spec is None or not spec.columns:
            raise KeyError(f"set_param: model {model!r} has no settable parameters "
                           f"({sorted(s.name for s in REGISTRY.values() if s.columns)})")
        cols = spec.columns
        if field not in cols:
            raise KeyError(f"set_param: {model} has no field {field!r} (fields: {sorted(cols)})")
        if (model, idx) not in self.system.slot_of:
            raise KeyError(f"set_param: no {model} with idx {idx!r} in case {self.system.case.name}")
        g = self.system.slot_of[(model, idx)]
        b = self._scenarios(scenarios)
        vals = np.broadcast_to(np.asarray(values, dtype=float), b.shape)
        if not np.all(np.isfinite(vals)):
            raise ValueError(f"set_param: {model}.{field} values must be finite")
        arr = _family_arrays(self)[spec.family]
        old = arr[b, g, cols[field]].copy()
        arr[b, g, cols[field]] = vals
        try:
            msg = spec.check_rows(arr[b, g]) if spec.check_rows is not None else None
            if msg is not None:
                raise ValueError(msg)
            self._check_lag(model, field, vals, g)
        except ValueError:
            arr[b, g, cols[field]] = old
            raise

    def _check_lag(self, model, field, vals, g) -> None:
        """Refuse a lag time constant (:data:`LAG_FIELDS`) whose decoupled mode RK4 cannot follow at
        this simulator's step (``dt > 2.785 T``). Only the time constant is checked: the
        eigenvalues of :func:`step_limit` are those of the case's own parameters."""
        if field not in LAG_FIELDS.get(model, ()):
            return
        fast = vals[(vals > 0) & (RK4_REAL_BOUND * vals < self.dt)]
        if fast.size:
            raise ValueError(f"set_param: {model}.{field} = {float(fast.min()):.4g} s of {self.system.gen_ids[g]} "
                             f"is too fast for the step dt = {self.dt:g} s "
                             f"(RK4 needs T >= {self.dt / RK4_REAL_BOUND:.4g} s): use a smaller dt")

    def get_param(self, model: str, idx, field: str) -> np.ndarray:
        g = self.system.slot_of[(model, idx)]
        spec = REGISTRY[model]
        return _family_arrays(self)[spec.family][:, g, spec.columns[field]].copy()

    def set_online(self, gen, online: bool, scenarios=None) -> None:
        """Trip or reconnect machine ``gen`` now (between ``advance`` calls).

        The same as ``add_events([GenSwitch(gen, self.t, online)], scenarios)``, without building
        the event (the environments call it every interval an agent switches).
        """
        self._queue([(self.t, ("gen", gen, bool(online)))], scenarios)

    def resynchronise(self, gen, scenarios=None) -> None:
        """Align a disconnected SOFC's inverter angle with its bus before it reconnects.

        The power-PI integral (the inverter angle) is set to the bus voltage angle now plus the
        angle offset the unit had at its initial operating point, so that closing the breaker
        starts from the pre-disturbance power instead of an arbitrary phase difference.
        Call it between ``advance`` calls, then ``set_online(gen, True)``.
        """
        sys_ = self.system
        g = sys_.gen_slot.get(gen)
        if g is None or sys_.mach[g, L.M_KIND] != L.MACH_SOFC:
            raise KeyError(f"resynchronise: {gen!r} is not a fuel cell of case {sys_.case.name}")
        if self.record != "all":
            raise ValueError("resynchronise needs the bus voltage phasors: build the Simulator with record='all'")
        last = self._last
        bus = sys_.gen_bus[g]
        for b in self._scenarios(scenarios):
            own = self._systems[self._point[b]]
            offset = own.x0[g, L.X_DELTA] - np.angle(own.pf.v[bus])
            self.x[b, g, L.X_DELTA] = np.angle(last.vphasor[b, -1, bus]) + offset

    def unwind_rotor(self, gen, scenarios=None) -> None:
        """Move a disconnected synchronous machine's rotor angle by whole turns to within half a
        turn of its terminal bus angle, before it reconnects.

        A unit that ran disconnected at a slip (a synchroniser's 0.18 Hz for a minute is ten
        turns) carries its rotor angle unwrapped; the EMF phasor, and so the physics, is the same
        after subtracting whole turns, but angle-separation checks (loss of synchronism) compare
        raw angles. Call it between ``advance`` calls, then ``set_online(gen, True)``.
        """
        sys_ = self.system
        g = sys_.gen_slot.get(gen)
        if g is None or g >= sys_.n_sync:
            raise KeyError(f"unwind_rotor: {gen!r} is not a synchronous machine of case {sys_.case.name}")
        if self.record != "all":
            raise ValueError("unwind_rotor needs the bus voltage phasors: build the Simulator with record='all'")
        bus = sys_.gen_bus[g]
        for b in self._scenarios(scenarios):
            d = self.x[b, g, L.X_DELTA]
            ref = np.angle(self._last.vphasor[b, -1, bus])
            self.x[b, g, L.X_DELTA] = d - 2.0 * np.pi * np.round((d - ref) / (2.0 * np.pi))

    def reset(self, scenarios=None, point=None) -> None:
        """Return scenarios to the initial state of an operating point, at rest.

        ``point``: None (each scenario's own point: 0, the case's, unless an earlier reset
        chose another), or an index of :meth:`add_point` (an int for all, or one per scenario).
        States, controller parameters (undoing ``set_param``), network condition and machine
        connection go back to the point's initial values; pending events are dropped; the
        status, the stop time and ``j_speed`` are cleared (a parked scenario runs again). With
        ``scenarios`` None the whole batch is reset and the time goes back to 0 with a fresh
        record history; otherwise the time runs on (the batch shares one clock), so events for
        a reset scenario are scheduled relative to ``t``.
        """
        b = self._scenarios(scenarios)
        if point is None:
            pt = self._point[b]
        else:
            pt = self._points_for(b, point)
            self._point[b] = pt
        x0, mach0, exc0, pss0, gov0 = self._point_rows
        # the ZIP solution starts afresh too (its scratch zeroed): same episode, same bits
        _reset_rows(b, pt, self.x, x0, self.mach, mach0, self.exc, exc0, self.pss, pss0, self.gov, gov0,
                    self.status, self.t_stop, self.j_speed, self._work[0], self._work[2], self._cur, self._k0)
        c0, k0 = self._cond0, self._k0.tolist()
        for i, p in zip(b.tolist(), pt.tolist()):
            self._cond[i] = c0[p]
            self._cond_k[i] = k0[p]
            self._pending[i] = []
        if scenarios is None:
            self._step = 0
            self._log = self._new_log()          # a fresh one: trajectories given out keep their rows
            self._record_now()

    def _points_for(self, b: np.ndarray, point) -> np.ndarray:
        """``point`` (an int, or one per scenario of ``b``) as a checked int64 array of ``b``'s shape."""
        given = np.asarray(point)
        pt = None
        if np.issubdtype(given.dtype, np.integer):
            try:                              # a copy (one per scenario: no broadcast needed)
                pt = (given if given.shape == b.shape else np.broadcast_to(given, b.shape)).astype(np.int64)
            except ValueError:
                pass
        if pt is not None and pt.size:
            vals = pt.tolist() if pt.size <= 16 else (int(pt.min()), int(pt.max()))    # small: no ufunc
            if min(vals) < 0 or max(vals) >= len(self._systems):
                pt = None
        if pt is None:
            raise ValueError(f"reset: point must be an operating point index in [0, {len(self._systems)}) "
                             f"(add_point), one or one per scenario, got {point!r}")
        return pt

    def park(self, scenarios) -> None:
        """Stop integrating the given scenarios until they are ``reset`` (status ``ST_PARKED``).

        A parked scenario costs almost nothing in ``advance`` (its records are NaN); this lets
        one Simulator hold idle slots, as the environments' vector env does.
        """
        b = self._scenarios(scenarios)
        self.status[b] = ST_PARKED
        self.t_stop[b] = self.t

    # ---------------- network pool ----------------
    def _pool_id(self, cond, point: int) -> int:
        """Pool id of network condition ``cond`` at operating point ``point`` (reduced once)."""
        key = (point, cond)
        k = self._pool_index.get(key)
        if k is None:
            k = len(self._pool)
            own = self._systems[point]
            entry = own.reduce(cond) + (own.zip_si, own.zip_sp)
            self._pool.append(entry)
            self._pool_conds.append(cond)
            self._pool_point.append(point)
            self._pool_index[key] = k
            store = self._pool_store
            if store is None or k >= store[0].shape[0]:      # grow by doubling: O(1) per new entry
                cap = max(8, 2 * k)
                grown = tuple(np.zeros((cap,) + np.shape(a), dtype=np.asarray(a).dtype) for a in entry)
                if store is not None:
                    for new_arr, old_arr in zip(grown, store):
                        new_arr[:k] = old_arr[:k]
                store = self._pool_store = grown
            for arr, a in zip(store, entry):
                arr[k] = a
            self._stacked = None
        return k

    def _transition(self, k: int, action) -> int:
        """Pool id of the condition after ``action`` on pool entry ``k`` (memoised)."""
        key = (k, action)
        k2 = self._trans.get(key)
        if k2 is None:
            pt = self._pool_point[k]
            k2 = self._trans[key] = self._pool_id(self._systems[pt].apply(self._pool_conds[k], action), pt)
        return k2

    def _stack(self):
        if self._stacked is None:
            n = len(self._pool)
            self._stacked = tuple(arr[:n] for arr in self._pool_store)
        return self._stacked

    # ---------------- integration ----------------
    def _schedule(self, t1: float):
        """Take every scenario's pending actions up to ``t1`` s: the switching arrays
        ``(sw_t, sw_s, nsw)`` of the kernel (times and pool states, per scenario)."""
        lim = t1 + 1e-9
        pending, cond_k, trans = self._pending, self._cond_k, self._trans
        rows, cols, times, states, who, count = [], [], [], [], [], []
        for b, pend in enumerate(pending):
            if not pend or pend[0][0] > lim:          # pending lists are sorted by time
                continue
            k = cond_k[b]
            n = c = 0
            last = -np.inf
            for t, action in pend:
                if t > lim:
                    break
                n += 1
                k2 = trans.get((k, action))
                k = k2 if k2 is not None else self._transition(k, action)
                if t - last < 1e-12:                  # simultaneous actions: one switching instant
                    states[-1] = k
                else:
                    rows.append(b)
                    cols.append(c)
                    times.append(t)
                    states.append(k)
                    c += 1
                    last = t
            pending[b] = pend[n:] if n < len(pend) else []
            who.append(b)
            count.append(c)
            cond_k[b] = k
            self._cond[b] = self._pool_conds[k]
        if not rows:                                  # no switching: the kernel only reads these
            if self._no_switch is None:
                self._no_switch = (np.full((self.batch, 1), np.inf), np.zeros((self.batch, 1), dtype=np.int64),
                                   np.zeros(self.batch, dtype=np.int64))
            return self._no_switch
        width = max(cols) + 1
        sw_t = np.full((self.batch, width), np.inf)
        sw_s = np.zeros((self.batch, width), dtype=np.int64)
        sw_t[rows, cols] = times
        sw_s[rows, cols] = states
        nsw = np.zeros(self.batch, dtype=np.int64)
        nsw[who] = count
        return sw_t, sw_s, nsw

    def record_bytes(self, duration: float) -> int:
        """Memory (bytes) that the records of ``duration`` s of integration take: five machine
        quantities (float64) and, with ``record="all"``, every bus voltage phasor (complex128),
        per scenario and record."""
        if self.record == "none":
            return 0
        nrec = int(duration / self.dt) // self.record_every
        nb_ = self.system.net.nb if self.record == "all" else 0
        return nrec * self.batch * (5 * 8 * self.system.ng + 16 * nb_)

    def advance(self, duration: float, keep: bool = True) -> Trajectory:
        """Integrate every scenario by ``duration`` s (a multiple of ``dt``); return the records.

        ``keep=False`` leaves the records out of the history that :meth:`trajectory` returns
        (for callers such as the environments that step indefinitely and only need each chunk).
        """
        n = duration / self.dt
        if not np.isfinite(n):
            raise ValueError(f"advance: duration must be a finite number of seconds, got {duration}")
        nsteps = int(round(n))
        if nsteps < 1 or abs(n - nsteps) > 1e-6:
            raise ValueError(f"advance: duration {duration} s must be a positive multiple of dt = {self.dt} s")
        need = self.record_bytes(duration)
        if need > 1 << 28 and need > (avail := available_memory()):      # /proc read only for big chunks
            raise ValueError(f"advance: the records of {duration:g} s ({nsteps} steps) need {need / 2**30:.1f} GiB "
                             f"of memory, {avail / 2**30:.1f} GiB is available: advance in shorter pieces "
                             f"or record less (record, record_every)")
        tiers.expect_steps(self.batch * nsteps)
        step0 = self._step
        t1 = (step0 + nsteps) * self.dt
        sw_t, sw_s, nsw = self._schedule(t1)
        zp, vcp, zop, vcop, gonp, zsp, zsip, zspp = self._stack()
        nrec = nsteps // self.record_every if self.record != "none" else 0
        kept = keep and nrec > 0
        # kept records go in place after the rows kept so far (no copy at the end); the kernel writes
        # every record row (NaN for a stopped scenario), so no fill is needed
        sys_ = self.system
        if kept:
            rec, rec0 = self._log.room(nrec), self._log.rows
        else:
            rec, rec0 = record_arrays(self.batch, nrec, sys_.ng, self._log.n_buses), 0
        clock = (step0, self.dt, nsteps, self.record_every, float(sys_.zip_vmin), self.omega_limit, rec0)
        with _threads(self.num_threads):
            self._run(clock, (self.x, self.mach, self.exc, self.pss, self.gov, self._cur), (sw_t, sw_s, nsw),
                      (zp, vcp, zop, vcop, gonp, zsp, zsip, zspp), rec,
                      (self.j_speed, self.status, self.t_stop), self._work)
        self._step = step0 + nsteps
        times = (step0 + self.record_every * np.arange(1, nrec + 1)) * self.dt
        chunk = self._log.commit(times) if kept else Trajectory.of(sys_, times, rec, self.record == "all")
        if nrec:
            self._last = chunk
        return chunk

    def run(self, t_end: float) -> Trajectory:
        """Advance to ``t_end`` and return the whole record since t = 0."""
        if not np.isfinite(t_end):
            raise ValueError(f"run: t_end must be a finite time, s, got {t_end}")
        if t_end <= self.t + 1e-12:
            raise ValueError(f"run: t_end ({t_end}) must be after the current time ({self.t})")
        n = (t_end - self.t) / self.dt
        if abs(n - round(n)) > 1e-6:
            lo, hi = self.t + np.floor(n) * self.dt, self.t + np.ceil(n) * self.dt
            raise ValueError(f"run: t_end = {t_end:g} s is not a whole number of steps dt = {self.dt:g} s from "
                             f"t = {self.t:g} s (the nearest ends: {lo:.6g} s and {hi:.6g} s)")
        self.advance(round(n) * self.dt)
        return self.trajectory()

    def trajectory(self) -> Trajectory:
        """Every record kept since t = 0 (or the last full :meth:`reset`). Its arrays are views of
        the records the simulator keeps, written once by the kernel (copy them before writing
        into them); later calls add rows after them and leave them as they are."""
        return self._log.trajectory()

    def _new_log(self) -> RecordLog:
        return RecordLog(self.system, self.batch, self.system.net.nb if self.record == "all" else 0)

    def _record_now(self):
        if self.record == "none":
            return
        sys_ = self.system
        zp, vcp, zop, vcop, gonp, zsp, zsip, zspp = self._stack()
        rd = np.zeros((self.batch, 1, sys_.ng))
        ro, rv, rp, rq = rd.copy(), rd.copy(), rd.copy(), rd.copy()
        rb = np.zeros((self.batch, 1, sys_.net.nb if self.record == "all" else 0), dtype=np.complex128)
        for b in range(self.batch):
            c = self._cur[b]
            self._kernel.record_point(self.x[b], self.mach[b], self.exc[b], self.pss[b], self.gov[b], zp[c], vcp[c],
                                      gonp[c], zsip[c], zspp[c], zsp[c], sys_.zip_vmin, zop[c], vcop[c],
                                      rd[b], ro[b], rv[b], rp[b], rq[b], rb[b])
        rec = self._log.room(1)
        for dst, src in zip(rec, (rd, ro, rv, rp, rq, rb)):
            dst[:, self._log.rows:self._log.rows + 1] = src
        self._last = self._log.commit(np.array([self.t]))

    # ---------------- diagnostics ----------------
    def derivatives(self, scenario: int = 0) -> np.ndarray:
        """State derivatives ``dx/dt`` of one scenario now, shape (ng, NSTATE)."""
        zp, vcp, zop, vcop, gonp, zsp, zsip, zspp = self._stack()
        c = self._cur[scenario]
        return self._kernel.derivatives_at(self.x[scenario], self.mach[scenario], self.exc[scenario],
                                           self.pss[scenario], self.gov[scenario], zp[c], vcp[c], gonp[c], zsip[c],
                                           zspp[c], zsp[c], self.system.zip_vmin)

    def status_text(self, scenario: int) -> str:
        s = int(self.status[scenario])
        txt = STATUS_TEXT[s]
        return txt if s == ST_OK else f"{txt} at t = {self.t_stop[scenario]:.4f} s"

