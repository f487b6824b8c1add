"""Run a dgenv case in ANDES (2.0) for cross-checking, with sanity checks on its results.

``run_andes(case, events, t_end, tstep)`` exports the case (``dgenv.cases.andes_export``), loads
it in ANDES with ``setup=False``, adds the events, runs the power flow and the time-domain
simulation (implicit trapezoid), and returns numpy arrays:

* ``t``; per machine idx (of our case) ``<id>.delta_rad``, ``<id>.omega_pu``, ``<id>.vt_pu``
  (terminal bus voltage), ``<id>.pe_pu`` (electrical power on the case's system base: the
  export keeps the base, so ANDES's ``Pe`` is already on it); per bus ``bus<idx>.v_pu``;
* ``pf_v``, ``pf_a``: power-flow voltage magnitudes and angles (rad) by bus idx;
* ``tds_wall_s``: wall time of ``ss.TDS.run()`` alone (it includes ANDES's TDS initialisation);
* ``warnings`` (export warnings, ANDES log warnings/errors, check results), ``suspect`` (a
  check failed: do not trust the run), ``ok`` (ANDES reported success), ``max_mismatch``
  (largest current mismatch found, pu on the system base) and ``max_mismatch_at`` (t, bus,
  branch-current scale), ``tstep``, ``n_not_converged`` (steps ANDES had to retry).

Events (times in s, impedances in pu on the case's system base, as ANDES ``Fault.rf/xf``):
``{"kind": "fault", "bus": b, "t_on": t1, "t_off": t2, "r": rf, "x": xf}`` (``t_off`` optional:
permanent fault; ``r`` default 0, ``x`` default 1e-4), ``{"kind": "line_trip", "line": idx,
"t": t}`` and ``{"kind": "line_close", "line": idx, "t": t}`` (ANDES ``Toggle`` on ``Line``; a
trip of an open line or a close of a closed one is an error).

ANDES step control (2.0.0 defaults, kept here): ``TDS.config.tstep = 1/30`` s, ``fixt = 1``
(fixed step), ``shrinkt = 1``: a step whose Newton iteration fails is retried with the step
multiplied by 0.9 (down to a minimum, then "Time step reduced to zero" and the run stops), and
the step grows back to ``tstep`` afterwards; ANDES also puts extra points at every event time
``+-1e-4`` s. ``TDS.config.criteria`` is set to 0 so that a loss of synchronism does not stop
the run.

Two departures from stock ANDES, both switchable, both needed for bolted faults on the IEEE-37
feeder:

* ``fault_restore="all"``: at fault clearing ANDES restores the pre-fault algebraic variables
  except the bus angles; on the feeder Newton then fails at every clearing tried (any bus, xf
  from 1e-4 to 1e-2, with or without AVR/PSS). Restoring the angles too (only Newton's starting
  point changes) makes every clearing converge; on WSCC-9 both give the same trajectories.
  ``"andes"`` keeps the stock behaviour.
* ``deenergize_islands=True``: a line trip that leaves loads without a source makes the ANDES
  Jacobian singular (several buses: NaN, run stops) or leaves an isolated bus at a meaningless
  voltage (ANDES zeroes its residuals). The runner switches the island's lines, loads and
  shunts off at the same instant (extra ``Toggle``s, switched on again if a ``line_close``
  re-energises it) and reports 0 V for its buses.

Sanity checks (ANDES solves the network in polar power-balance form, where V = 0 is an
exact but unphysical root at a bus without shunt):

1. TDS failure: ``TDS.run`` not successful, "time step reduced to zero", initialisation test
   failed, or the run ended before ``t_end``.
2. NaN / inf anywhere in the stored variables.
3. A bus pinned at about 0 V (below ``v_pin``) over a whole constant-topology interval after a
   fault has been cleared although it is connected to a source (machine, PV or Slack bus).
4. Current mismatch: at every stored instant the current balance ``sum I = 0`` is recomputed at
   every bus without a source from the stored voltages, the line pi models (as ANDES writes
   them), shunts, active faults and the loads (ANDES's ``Req/Xeq``, ``Ipeq/Iqeq``, ``Ppf/Qpf``
   weighted by the PQ config). At a spurious V = 0 root the power balance holds but the current
   balance does not. A mismatch above ``mismatch_atol`` and ``mismatch_rtol`` times the sum of
   the branch current magnitudes at the bus, at a bus connected to a source, is flagged.

Topology for the checks: a sample stored at an event time holds the state before that event
(ANDES stores a step, then applies the switches due at its time).

Induction motors (``Motor3``; ``docs/validation_motor.md``): the export replaces the motor's
PQ load by ANDES's ``Motor3`` plus a ``Shunt`` (see ``dgenv.cases.andes_export``). ANDES's own
power-flow guess for a motor (slip 1, ``vd = vq = Iq = 0``) leaves seven Jacobian entries zero
at the first Newton iteration; they become nonzero at the second, and ANDES 2.0.0 reuses the
first symbolic factorisation: KLU (its default) then crashes with a segmentation fault, or
(start with only the slip set) its Newton steps go astray to a spurious root (motor bus at
-0.02 pu, slip 0.99) that it reports as converged; UMFPACK raises and refactorises, SciPy
refactorises every time. The runner therefore starts ANDES's power flow at the motor's dgenv
steady state (all eleven Motor3 variables, set after ``PFlow.init``): every entry is nonzero
from the start, and Newton (KLU or UMFPACK) converges in 3 iterations to the same operating
point (``tests/test_motor_andes.py`` checks it against dgenv's power flow to 1e-6). Per motor
idx the results add ``<id>.slip``, ``<id>.omega_pu`` (``1 - slip``), ``<id>.delta_rad`` (0, as
in dgenv), ``<id>.vt_pu``, ``<id>.pe_pu`` (``-P``, generator convention as dgenv),
``<id>.p_pu``, ``<id>.q_pu`` (consumed), ``<id>.te_pu``, ``<id>.e1d``, ``<id>.e1q``; the
current-mismatch check counts the motor's current (from ``Id``, ``Iq``) as a load current.

Not checks: a loss of synchronism (rotor-angle spread above 180 degrees) and an island without
a source are reported in ``warnings`` but do not make the run suspect.
"""
from __future__ import annotations

import contextlib
import logging
import math
import os
import tempfile
import time
from typing import Any

import numpy as np

from dgenv.cases.andes_export import _export, as_dict, load_weights
from dgenv.sim.models import by_group

__all__ = ["run_andes", "run_andes_pflow"]

_MACHINES = by_group("synchronous")
_SOURCES = _MACHINES + by_group("static_gen")


class _Capture(logging.Handler):
    """Keeps ANDES warnings and errors; counts the steps that did not converge (a debug
    message), which ANDES retries with a step shrunk by 0.9."""

    _NOT_CONVERGED = "Anticipated time step t=%g did not converge"

    def __init__(self):
        super().__init__(level=logging.DEBUG)
        self.messages: list[str] = []
        self.n_not_converged = 0

    def emit(self, record):
        if record.levelno < logging.WARNING:
            if record.msg == self._NOT_CONVERGED:
                self.n_not_converged += 1
            return
        try:
            self.messages.append(record.getMessage())
        except Exception:  # pragma: no cover - a broken log record must not stop the run
            self.messages.append(str(record.msg))


@contextlib.contextmanager
def _quiet_andes():
    """Silence the ``andes`` logger and capture its warnings and errors."""
    lg = logging.getLogger("andes")
    saved = (lg.handlers[:], lg.level, lg.propagate)
    cap = _Capture()
    lg.handlers = [cap]
    lg.propagate = False
    lg.setLevel(logging.DEBUG)
    try:
        yield cap
    finally:
        lg.handlers, lg.level, lg.propagate = saved[0], saved[1], saved[2]


def _load(case: dict, load_model, tmpdir: str):
    """Export ``case``, write it, ``andes.load(..., setup=False)``; returns (ss, warnings, maps)."""
    import json

    import andes

    out, warnings, maps = _export(case, load_model)
    path = os.path.join(tmpdir, f"{case.get('name', 'case')}_andes.json")
    with open(path, "w") as f:
        json.dump(out, f)
    ss = andes.load(path, setup=False, no_output=True, default_config=True)
    if ss is None:
        raise RuntimeError("andes.load failed on the exported case")
    mva = float((case.get("system") or {}).get("mva", 100.0))
    if abs(float(ss.config.mva) - mva) > 1e-12 * mva:
        raise RuntimeError(f"ANDES System.mva = {ss.config.mva}, expected {mva}")
    # load model: already in the file's _config; set explicitly as well, so that both tools
    # use the same load model
    for k, v in load_weights(case, load_model).items():
        setattr(ss.PQ.config, k, v)
    ss.PQ.config.pq2z = 0
    return ss, warnings, maps


def _motor_start(ss, maps):
    """Make ``PFlow.init`` start every exported motor at its dgenv steady state (see the module
    docstring: ANDES's own guess breaks KLU)."""
    motors = (maps or {}).get("motors") or {}
    if not motors:
        return
    init0 = ss.PFlow.init
    M = ss.Motor3

    def init():
        init0()
        for idx, m in motors.items():
            uid = M.idx2uid(idx)
            for name, val in m["init"].items():
                var = getattr(M, name)
                arr = ss.dae.x if var.v_code == "x" else ss.dae.y
                arr[var.a[uid]] = val
        ss.vars_to_models()
        return ss.dae.xy

    ss.PFlow.init = init


def _pf(ss, warnings, maps=None):
    _motor_start(ss, maps)
    ss.PFlow.run()
    if not ss.PFlow.converged:
        raise RuntimeError("ANDES power flow did not converge" +
                           (f": {'; '.join(warnings[-3:])}" if warnings else ""))
    idx = list(ss.Bus.idx.v)
    return ({b: float(v) for b, v in zip(idx, ss.Bus.v.v)},
            {b: float(a) for b, a in zip(idx, ss.Bus.a.v)})


def run_andes_pflow(case, *, load_model="z") -> dict:
    """ANDES power flow of ``case``: ``{"v": {bus: pu}, "a": {bus: rad}, "iterations": n,
    "warnings": [...]}``. Raises ``RuntimeError`` when it does not converge."""
    case = as_dict(case)
    with tempfile.TemporaryDirectory(prefix="dgenv_andes_") as tmp, _quiet_andes() as cap:
        ss, warnings, maps = _load(case, load_model, tmp)
        ss.setup()
        try:
            v, a = _pf(ss, warnings + cap.messages, maps)
        finally:
            warnings = warnings + [f"ANDES: {m}" for m in cap.messages]
        return {"v": v, "a": a, "iterations": int(ss.PFlow.niter), "warnings": warnings}


# ----------------------------------------------------------------------------------------------
# events and topology


def _normalise_events(case: dict, events: list[dict]):
    """Validated events, the line status timeline, and the sorted distinct event times."""
    lines = {rec["idx"]: int(rec.get("u", 1)) for rec in case.get("Line") or []}
    buses = {rec["idx"] for rec in case.get("Bus") or []}
    faults, toggles = [], []
    for i, ev in enumerate(events):
        kind = ev.get("kind")
        if kind == "fault":
            if ev["bus"] not in buses:
                raise ValueError(f"event {i}: fault at unknown bus {ev['bus']!r}")
            t_on = float(ev["t_on"])
            t_off = ev.get("t_off")
            t_off = None if t_off is None else float(t_off)
            if t_off is not None and t_off <= t_on:
                raise ValueError(f"event {i}: t_off <= t_on")
            faults.append(dict(bus=ev["bus"], t_on=t_on, t_off=t_off, r=float(ev.get("r", 0.0)),
                               x=float(ev.get("x", 1e-4))))
        elif kind in ("line_trip", "line_close"):
            if ev["line"] not in lines:
                raise ValueError(f"event {i}: unknown line {ev['line']!r}")
            toggles.append(dict(line=ev["line"], t=float(ev["t"]), close=(kind == "line_close")))
        else:
            raise ValueError(f"event {i}: unknown kind {kind!r}")
    status = dict(lines)
    for tg in sorted(toggles, key=lambda e: e["t"]):
        want = 1 if tg["close"] else 0
        if status[tg["line"]] == want:
            raise ValueError(f"line {tg['line']!r} is already {'closed' if want else 'open'} "
                             f"at t={tg['t']}")
        status[tg["line"]] = want
    times = sorted({f["t_on"] for f in faults} | {f["t_off"] for f in faults if f["t_off"] is not None}
                   | {tg["t"] for tg in toggles})
    return faults, toggles, times


def _components(nb, edges):
    parent = list(range(nb))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in edges:
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[ri] = rj
    return np.array([find(i) for i in range(nb)])


def _plan(case: dict, maps: dict, faults, toggles, times, deenergize: bool) -> list[dict]:
    """Device status on each interval between event times (index 0: before the first event;
    index s: events at ``times[:s]`` applied), as ANDES will have it."""
    buses = [rec["idx"] for rec in case.get("Bus") or []]
    b2u = {b: k for k, b in enumerate(buses)}
    nb = len(buses)
    src = np.zeros(nb, bool)
    for m in _SOURCES:
        for rec in case.get(m) or []:
            if rec.get("u", 1):
                src[b2u[rec["bus"]]] = True
    lines = {rec["idx"]: (b2u[rec["bus1"]], b2u[rec["bus2"]], int(rec.get("u", 1)))
             for rec in case.get("Line") or []}
    motors = maps.get("motors") or {}
    replaced = {m["pq"] for m in motors.values()}
    pqs = {rec["idx"]: (b2u[rec["bus"]], int(rec.get("u", 1))) for rec in case.get("PQ") or []
           if rec["idx"] not in replaced}
    shunts = {rec["idx"]: (b2u[rec["bus"]], int(rec.get("u", 1)), None)
              for rec in case.get("Shunt") or []}
    shunts.update({m["shunt"]: (b2u[m["bus"]], 1, None) for m in motors.values() if m["shunt"]})
    mots = {idx: b2u[m["bus"]] for idx, m in motors.items()}
    for ln, names in maps["line_end_shunts"].items():
        rec = next(r for r in case["Line"] if r["idx"] == ln)
        for name in names:
            end = 1 if name.endswith(":end1") else 2
            shunts[name] = (b2u[rec[f"bus{end}"]], int(rec.get("u", 1)), ln)
    out = []
    for s in range(len(times) + 1):
        t_mid = -math.inf if s == 0 else times[s - 1]
        user = {ln: u for ln, (_, _, u) in lines.items()}
        for tg in sorted(toggles, key=lambda e: e["t"]):
            if tg["t"] <= t_mid:
                user[tg["line"]] = 1 if tg["close"] else 0
        comp = _components(nb, [(i, j) for ln, (i, j, _) in lines.items() if user[ln]])
        live_roots = set(comp[src].tolist())
        live = np.array([comp[k] in live_roots for k in range(nb)])
        off = ~live if (deenergize and s > 0) else np.zeros(nb, bool)
        line_on = {ln: int(user[ln] and not off[i]) for ln, (i, j, _) in lines.items()}
        pq_on = {k: int(u and not off[b]) for k, (b, u) in pqs.items()}
        sh_on = {k: int((user[ln] if ln is not None else u) and not off[b])
                 for k, (b, u, ln) in shunts.items()}
        mo_on = {k: int(not off[b]) for k, b in mots.items()}
        act = [k for k, f in enumerate(faults)
               if f["t_on"] <= t_mid and (f["t_off"] is None or f["t_off"] > t_mid)]
        cleared = any(f["t_off"] is not None and f["t_off"] <= t_mid for f in faults)
        out.append(dict(line_on=line_on, pq_on=pq_on, sh_on=sh_on, mo_on=mo_on, live=live, comp=comp,
                        src=src, faults=act, after_clear=cleared,
                        dead=[buses[k] for k in np.where(~live)[0]]))
    return out


def _full_fault_restore(fault):
    """Make ANDES's Fault restore *all* algebraic variables at clearing, bus angles included.

    ANDES 2.0.0 stores ``dae.y[Bus.n:]`` when a fault is applied and writes it back when it is
    cleared: every algebraic variable except the bus angles, which keep their fault-on values.
    On a radial feeder most bus voltages collapse during a bolted fault, their angles drift
    freely, and Newton fails from that mixed starting point at every clearing tried
    ("Time step reduced to zero"), whatever ``xf``. Only Newton's starting point changes.
    """
    store = {}
    apply0, clear0 = fault.tf.callback, fault.tc.callback

    def apply(is_time):
        act = apply0(is_time)
        if act:
            store["y"] = np.array(fault.system.dae.y)
        return act

    def clear(is_time):
        act = clear0(is_time)
        if act and fault.config.restore and "y" in store and len(store["y"]) == len(fault.system.dae.y):
            fault.system.dae.y[:] = store["y"]
        return act

    fault.tf.callback, fault.tc.callback = apply, clear


# ----------------------------------------------------------------------------------------------


def run_andes(case, events: list[dict], t_end: float, tstep: float | None, *,
              load_model="z", fault_restore: str = "all", deenergize_islands: bool = True,
              v_pin: float = 0.05, mismatch_atol: float = 1e-3,
              mismatch_rtol: float = 1e-2, switch_eps: float | None = None) -> dict:
    """Time-domain run of ``case`` (raw format-v1 dict or ``dgenv.cases.Case``) in ANDES; see
    the module docstring.

    ``tstep=None`` keeps ANDES's default step (``TDS.config.tstep = 1/30`` s).
    ``fault_restore``: ``"all"`` (default) restores every algebraic variable, bus angles
    included, at fault clearing (see ``_full_fault_restore``); ``"andes"`` keeps ANDES's own
    restoration (all but the bus angles), which fails at clearing on the IEEE-37 feeder.
    ``deenergize_islands``: after an event that leaves an island without a source, switch its
    lines, loads and shunts off in ANDES at the same instant (with extra ``Toggle``s) and report
    0 V for its buses: in ANDES a source-less island of several buses makes the Jacobian
    singular (NaN), and a single isolated bus keeps a meaningless voltage.
    ``switch_eps``: ANDES puts extra steps at every event time ``+-eps`` (``None``: its own
    ``eps = 1e-4`` s). Its implicit trapezoid starts the step after an event from the
    *pre-event* derivatives (``f0`` is not re-evaluated after the switch), an error of about
    ``eps/2 * (f_post - f_pre)`` in every state (for a motor's transient EMF at a fault, ~1e-3
    pu; ``docs/validation_motor.md``); a smaller ``eps`` (e.g. 1e-7) shrinks it in proportion.
    """
    case = as_dict(case)
    if fault_restore not in ("all", "andes"):
        raise ValueError("fault_restore must be 'all' or 'andes'")
    faults, toggles, times = _normalise_events(case, events)
    with tempfile.TemporaryDirectory(prefix="dgenv_andes_") as tmp, _quiet_andes() as cap:
        ss, warnings, maps = _load(case, load_model, tmp)
        plan = _plan(case, maps, faults, toggles, times, deenergize_islands)
        if plan[0]["dead"]:
            warnings.append(f"bus(es) {plan[0]['dead']} in an island without a source at t=0")
        for k, f in enumerate(faults):
            rec = {"idx": f"dgenv_fault_{k}", "bus": f["bus"], "tf": f["t_on"], "rf": f["r"],
                   "xf": f["x"]}
            if f["t_off"] is not None:
                rec["tc"] = f["t_off"]
            ss.add("Fault", rec)
        n_tg = 0
        for s in range(1, len(plan)):
            prev, cur, t_s = plan[s - 1], plan[s], times[s - 1]
            for model, key in (("Line", "line_on"), ("PQ", "pq_on"), ("Shunt", "sh_on"),
                               ("Motor3", "mo_on")):
                for dev, on in cur[key].items():
                    if on != prev[key][dev]:
                        ss.add("Toggle", {"idx": f"dgenv_toggle_{n_tg}", "model": model,
                                          "dev": dev, "t": t_s})
                        n_tg += 1
            newly_dead = sorted(set(cur["dead"]) - set(prev["dead"]), key=str)
            if newly_dead and deenergize_islands:
                warnings.append(f"t={t_s}: bus(es) {newly_dead} left without a source; their "
                                "lines, loads and shunts are switched off in ANDES (0 V reported)")
        ss.setup()
        if switch_eps is not None:
            store0 = ss.store_switch_times      # called by TDS.init and on event refreshes
            ss.store_switch_times = lambda models, eps=None: store0(models, eps=float(switch_eps))
        if fault_restore == "all" and ss.Fault.n:
            _full_fault_restore(ss.Fault)
        pf_v, pf_a = _pf(ss, warnings + cap.messages, maps)

        ss.TDS.config.tf = float(t_end)
        if tstep is not None:
            ss.TDS.config.tstep = float(tstep)
        ss.TDS.config.no_tqdm = 1
        ss.TDS.config.criteria = 0          # keep integrating through a loss of synchronism
        t0 = time.perf_counter()
        ok = ss.TDS.run()
        wall = time.perf_counter() - t0
        res = _collect(case, ss, maps, faults, plan, times, t_end, v_pin, mismatch_atol,
                       mismatch_rtol, deenergize_islands)
        ok = bool(ok) and not ss.TDS.busted
        checks = res.pop("_checks")
        if not ok:
            checks.insert(0, "TDS failed: " + (ss.TDS.err_msg or "TDS.run returned False"))
        if ss.TDS.test_ok is False:
            checks.insert(0, "TDS initialisation test failed (nonzero residuals at t=0)")
        warnings = warnings + [f"ANDES: {m}" for m in cap.messages] + checks
        suspect = bool(res.pop("_suspect")) or not ok or ss.TDS.test_ok is False
        if any("reduced to zero" in m.lower() for m in cap.messages):
            suspect = True
        n_nc = cap.n_not_converged
        if n_nc:
            warnings.append(f"ANDES retried {n_nc} time step(s) that did not converge "
                            "(step shrunk by 0.9 each time)")
        res.update(pf_v=pf_v, pf_a=pf_a, tds_wall_s=wall, warnings=warnings, suspect=suspect,
                   ok=ok, tstep=float(ss.TDS.config.tstep), n_not_converged=n_nc)
        return res


def _collect(case, ss, maps, faults, plan, times, t_end, v_pin, atol, rtol, deenergize) -> dict:
    ts = ss.dae.ts
    t = np.asarray(ts.t, dtype=float).ravel()
    X = np.asarray(ts.x, dtype=float).reshape(len(t), -1)
    Y = np.asarray(ts.y, dtype=float).reshape(len(t), -1)
    out: dict[str, Any] = {"t": t}
    checks: list[str] = []
    suspect = False

    # machines (addresses are read after the run: ANDES 2.0 compacts the DAE at TDS init)
    idx_maps = maps["idx"]
    deltas = []
    for m in _MACHINES:
        syn = getattr(ss, m)
        for rec in case.get(m) or []:
            aidx = idx_maps.get(m, {}).get(rec["idx"], rec["idx"])
            uid = syn.idx2uid(aidx)
            out[f"{rec['idx']}.delta_rad"] = X[:, syn.delta.a[uid]]
            out[f"{rec['idx']}.omega_pu"] = X[:, syn.omega.a[uid]]
            out[f"{rec['idx']}.vt_pu"] = Y[:, syn.v.a[uid]]
            out[f"{rec['idx']}.pe_pu"] = Y[:, syn.Pe.a[uid]]
            if rec.get("u", 1):
                deltas.append(out[f"{rec['idx']}.delta_rad"])
    motors = maps.get("motors") or {}
    M = getattr(ss, "Motor3", None)
    mot_rows = []                      # (idx, bus, consumed current) per motor
    for idx, m in motors.items():
        uid = M.idx2uid(idx)
        slip = X[:, M.slip.a[uid]]
        p, q = Y[:, M.p.a[uid]], Y[:, M.q.a[uid]]
        out[f"{idx}.slip"] = slip
        out[f"{idx}.omega_pu"] = 1.0 - slip
        out[f"{idx}.delta_rad"] = np.zeros_like(slip)
        out[f"{idx}.vt_pu"] = Y[:, M.v.a[uid]]
        out[f"{idx}.pe_pu"] = -p
        out[f"{idx}.p_pu"] = p
        out[f"{idx}.q_pu"] = q
        out[f"{idx}.te_pu"] = Y[:, M.te.a[uid]]
        out[f"{idx}.e1d"] = X[:, M.e1d.a[uid]]
        out[f"{idx}.e1q"] = X[:, M.e1q.a[uid]]
        # consumed current in the network frame: vd + j vq = j V, so I = -j (Id + j Iq)
        mot_rows.append((idx, m["bus"], -1j * (Y[:, M.Id.a[uid]] + 1j * Y[:, M.Iq.a[uid]])))
    bus_idx = list(ss.Bus.idx.v)
    assert bus_idx == [rec["idx"] for rec in case["Bus"]]
    Vm = Y[:, ss.Bus.v.a].copy()
    Va = Y[:, ss.Bus.a.a]

    # 1b. ended early
    if len(t) == 0 or t[-1] < float(t_end) - 1e-6:
        checks.append(f"TDS ended at t={t[-1] if len(t) else float('nan'):.4f} s < t_end={t_end}")
        suspect = True
    # 2. NaN
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        bad = np.where(~(np.isfinite(X).all(1) & np.isfinite(Y).all(1)))[0]
        checks.append(f"non-finite values in the ANDES results from t={t[bad[0]]:.4f} s")
        suspect = True

    # angle spread (information)
    if len(deltas) > 1:
        D = np.vstack(deltas)
        spread = np.nanmax(D, 0) - np.nanmin(D, 0)
        if np.nanmax(spread) > math.pi:
            k = int(np.nanargmax(spread > math.pi))
            checks.append(f"rotor-angle spread exceeds 180 deg from t={t[k]:.3f} s "
                          "(loss of synchronism)")

    # topology per sample: events at times < t applied (a sample at an event time is pre-event)
    seg = np.searchsorted(np.asarray(times, dtype=float), t - 1e-9, side="left")
    nb = len(bus_idx)
    b2u = {b: k for k, b in enumerate(bus_idx)}
    L = ss.Line
    lb1 = np.array([b2u[b] for b in L.bus1.v], int)
    lb2 = np.array([b2u[b] for b in L.bus2.v], int)
    yh = (L.g1.v + 0.5 * L.g.v) + 1j * (L.b1.v + 0.5 * L.b.v)
    yhk = 1.0 / ((L.r.v + 1e-8) + 1j * (L.x.v + 1e-8))
    m_tap = L.tap.v * np.exp(1j * L.phi.v)
    S, PQ = ss.Shunt, ss.PQ
    cfg = PQ.config
    fault_bus = [b2u[f["bus"]] for f in faults]
    fault_y = [1.0 / complex(f["r"], f["x"]) for f in faults]

    V = Vm * np.exp(1j * Va)
    max_mm, worst, mm_at, dead_mm = 0.0, None, None, 0.0
    pinned, dead_any = set(), set()
    for s, st in enumerate(plan):
        rows = np.where(seg == s)[0]
        if len(rows) == 0:
            continue
        live, src = st["live"], st["src"]
        if s > 0:
            dead_any.update(st["dead"])
        Ymat = np.zeros((nb, nb), complex)
        Yabs = np.zeros((nb, nb))
        for k, li in enumerate(L.idx.v):
            if not st["line_on"][li]:
                continue
            i, j = lb1[k], lb2[k]
            a11 = (yh[k] + yhk[k]) / abs(m_tap[k]) ** 2
            a12 = -yhk[k] / np.conj(m_tap[k])
            a21 = -yhk[k] / m_tap[k]
            a22 = yh[k] + yhk[k]             # ANDES uses the bus1-side shunt at both ends
            for (p, q, val) in ((i, i, a11), (i, j, a12), (j, i, a21), (j, j, a22)):
                Ymat[p, q] += val
                Yabs[p, q] += abs(val)
        for k in range(S.n):
            if st["sh_on"].get(S.idx.v[k], S.u.v[k]):
                p = b2u[S.bus.v[k]]
                Ymat[p, p] += S.g.v[k] + 1j * S.b.v[k]
        for k in st["faults"]:
            Ymat[fault_bus[k], fault_bus[k]] += fault_y[k]
        # loads: the t >= 0 form of ANDES's PQ equations
        Vs = V[rows]
        Iload = np.zeros((len(rows), nb), complex)
        for k in range(PQ.n):
            if not st["pq_on"].get(PQ.idx.v[k], PQ.u.v[k]):
                continue
            p = b2u[PQ.bus.v[k]]
            Ymat[p, p] += cfg.p2z * PQ.Req.v[k] - 1j * cfg.q2z * PQ.Xeq.v[k]
            vk = Vs[:, p]
            big = np.abs(vk) > 1e-3
            safe = np.where(big, vk, 1.0)
            Iload[:, p] += np.where(big, (cfg.p2i * PQ.Ipeq.v[k] - 1j * cfg.q2i * PQ.Iqeq.v[k])
                                    * safe / np.abs(safe), 0)
            Iload[:, p] += np.where(big, (cfg.p2p * PQ.Ppf.v[k] - 1j * cfg.q2q * PQ.Qpf.v[k])
                                    / np.conj(safe), 0)
        for idx, mb, cur in mot_rows:
            if st["mo_on"].get(idx, 1):
                Iload[:, b2u[mb]] += cur[rows]
        Inet = Vs @ Ymat.T + Iload
        scale = np.abs(Vs) @ Yabs.T
        check = ~src                      # buses without a source
        mm = np.abs(Inet[:, check])
        cols = np.where(check)[0]
        if mm.size:
            r, c = np.unravel_index(np.argmax(mm), mm.shape)
            if mm[r, c] > max_mm:
                max_mm = float(mm[r, c])
                mm_at = (float(t[rows[r]]), bus_idx[cols[c]], float(scale[r, cols[c]]))
            bad = (mm > atol) & (mm > rtol * scale[:, check])
            bad_live = bad & live[cols][None, :]
            if bad_live.any() and worst is None:
                r, c = np.argwhere(bad_live)[0]
                worst = (t[rows[r]], bus_idx[cols[c]], float(mm[r, c]), float(scale[r, cols[c]]))
            if (bad & ~live[cols][None, :]).any():
                dead_mm = max(dead_mm, float(mm[bad & ~live[cols][None, :]].max()))
        # buses pinned at ~0 V after a fault clearing although connected to a source
        if st["after_clear"] and not st["faults"]:
            low = (Vm[rows] < v_pin).all(0) & live
            pinned.update(bus_idx[k] for k in np.where(low)[0])
        if deenergize and s > 0:
            Vm[np.ix_(rows, np.where(~live)[0])] = 0.0
    for k, b in enumerate(bus_idx):
        out[f"bus{b}.v_pu"] = Vm[:, k]
    if worst is not None:
        checks.append(f"current mismatch {worst[2]:.3g} pu (branch currents {worst[3]:.3g} pu) at "
                      f"bus {worst[1]!r}, t={worst[0]:.4f} s: spurious ANDES solution")
        suspect = True
    if pinned:
        checks.append(f"bus(es) {sorted(pinned, key=str)} pinned below {v_pin} pu after fault "
                      "clearing although connected to a source (ANDES V=0 root)")
        suspect = True
    if dead_any and not deenergize:
        checks.append(f"bus(es) {sorted(dead_any, key=str)} in an island without a source"
                      + (f"; ANDES voltages there are meaningless (current mismatch up to "
                         f"{dead_mm:.3g} pu)" if dead_mm else ""))
    out["max_mismatch"] = max_mm
    out["max_mismatch_at"] = mm_at
    out["_checks"] = checks
    out["_suspect"] = suspect
    return out
