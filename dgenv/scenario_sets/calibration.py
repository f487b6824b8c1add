"""Calibration tables: critical clearing times per operating point, fault location, mode and code.

The scenario samplers (:mod:`dgenv.scenario_sets.sampling`) read, for every case, the package
file ``dgenv/scenario_sets/cct_<case>.csv`` written by :func:`write_cct_table` (command:
``python -m dgenv.scenario_sets --case CASE --cct``). Its rows:

- ``code`` 0 (bolted three-phase fault), ``r`` = 0: the critical clearing time (CCT) of every
  fault location and clearing mode at every operating point of :data:`OPERATING_POINTS` (the
  case profiles' grids, :data:`dgenv.cases.profiles.PROFILES`);
- ``code`` 1, 2, 3 (line-ground, line-line-ground, line-line, bolted) and ``code`` 0 through a
  fault resistance ``r`` of :data:`R_LEVELS` (pu, system base): the CCT at the nominal operating
  point only (at other points the samplers scale it, :meth:`CctTable.estimate`);
- ``code`` 4 (loss of line, no fault) and 5 (loss of the load at a bus), at every operating
  point: ``cct_s`` is ``inf`` when the network survives the permanent loss, ``0`` when it does
  not (with the verdict).

A fault location is a line ``a-b`` with the fault at its ``a`` end (PST's convention), for every
in-service line that is not a transformer: a fault at a DG's terminals cleared by opening its
transformer is a DG trip, and the infinite bus cannot be faulted. ``cct_s`` is the longest
clearing time found stable (s, after the fault starts at :data:`T_FAULT`), bracketed to within
:data:`TOL` by a batched bisection; ``0`` means unstable for the shortest clearing time tried
(:data:`LO`: typically a trip that islands DGs with more load than they carry), ``inf`` still
stable at the longest (:data:`HI`); ``nan`` (``non-monotonic``) that stability does not
change once with the clearing time over the samplers' bands (:func:`_check_monotonic`), so no
band can be promised there and the samplers skip it. Verdict: :func:`dgenv.metrics.verdict` (island aware) at
:data:`T_END`, the environments' horizon, with the case's fixed controllers and no agent action.
"""

from __future__ import annotations

import csv
import io
import math
import os
from functools import lru_cache

import numpy as np

from ..atomic import write_text_atomic
from ..cases.profiles import NOMINAL, PROFILES
from ..metrics import verdict
from ..scenarios import system_for
from ..sim.engine import Simulator
from ..sim.events import line_fault, pst_disturbance

T_FAULT = 0.1        # s, fault instant (the environments' default)
T_END = 5.0          # s, end of the simulated window (the environments' horizon)
LO, HI = 0.005, 1.0  # s, shortest and longest clearing times tried
TOL = 2e-3           # s, bisection bracket
POINTS = 8           # interior clearing times per bisection step (one batch)
RECORD_S = 0.01      # s, record interval used by the verdict
R_LEVELS = (0.005, 0.01, 0.02, 0.05)   # pu (system base), fault resistances of the table
#: clearing time / CCT of the samplers' severity bands (checked here, see :func:`batched_cct`)
BAND_RATIOS = {"stable": (0.4, 0.7), "near-critical": (0.8, 1.1), "beyond-critical": (1.2, 2.0)}
ABSOLUTE_CLEARING = (0.05, 0.30)       # s, clearing range where the CCT is infinite or zero
CHECK_RATIOS = (0.4, 0.5, 0.6, 0.7, 1.2, 1.35, 1.5, 1.65, 1.8, 2.0)
CHECK_ABSOLUTE = (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)

#: ``(load_scale, dispatch_scale, substation_x_scale)`` of each case's operating points: the
#: case profiles' ``operating_points`` (:data:`dgenv.cases.profiles.PROFILES`, which also say
#: why each grid reaches as far as it does)
OPERATING_POINTS = {case: p.operating_points for case, p in PROFILES.items()}
MODES = ("trip", "keep")
COLUMNS = ("load_scale", "dispatch_scale", "substation_x_scale", "code", "r", "a", "b", "mode", "cct_s",
           "verdict_above")


def package_dir() -> str:
    return os.path.dirname(os.path.abspath(__file__))


def table_path(case: str) -> str:
    return os.path.join(package_dir(), f"cct_{case}.csv")


def fault_locations(case: str) -> list:
    """``(a, b)`` of every in-service, non-transformer line of ``case`` (fault at the ``a`` end)."""
    system = system_for(case)
    infinite = {system.net.bus_ids[i] for i in system.infinite_bus}
    return [(ln["bus1"], ln["bus2"]) for ln in system.case.records("Line")
            if not ln.get("trans") and ln["bus1"] not in infinite]


def load_buses(case: str) -> list:
    """Buses with a plain load (not a motor's operating point), in case order (code 5 sites)."""
    system = system_for(case)
    motors = {r["pq"] for r in system.case.records("Motor3")}
    out = []
    for ld in system.case.records("PQ"):
        if ld["idx"] not in motors and ld["p0"] > 0 and ld["bus"] not in out:
            out.append(ld["bus"])
    return out


def _verdicts(system, event_lists, chunk: int = 256) -> list:
    """Island-aware verdict of each event list, simulated open loop to :data:`T_END` in batches."""
    probe = Simulator(system, record="none")
    every = max(1, int(round(RECORD_S / probe.dt)))
    out = []
    for start in range(0, len(event_lists), chunk):
        part = event_lists[start:start + chunk]
        sim = Simulator(system, batch=len(part), dt=probe.dt, record="gens", record_every=every)
        for k, events in enumerate(part):
            sim.add_events(events, scenarios=[k])
        traj = sim.run(T_END)
        out += [verdict(sim, traj, k)["verdict"] for k in range(len(part))]
    return out


def batched_cct(system, specs) -> list:
    """``(cct_s, verdict_above)`` of each ``(a, b, mode, code, r)`` fault on ``system``.

    All specs are bisected together: every step simulates :data:`POINTS` clearing times inside
    each open bracket in one batch, and keeps the sub-bracket where the verdict first turns
    unstable (as :func:`dgenv.metrics.critical_clearing_time`).
    """
    net = system.net

    def events(spec, tc):
        a, b, mode, code, r = spec
        return line_fault(net, a, b, T_FAULT, round(T_FAULT + tc, 9), mode, r, 0.0, code)

    n = len(specs)
    edge = _verdicts(system, [events(s, LO) for s in specs] + [events(s, HI) for s in specs])
    out = [None] * n
    open_ = {}
    for k in range(n):
        if edge[k] != "stable":
            out[k] = (0.0, edge[k])
        elif edge[n + k] == "stable":
            out[k] = (math.inf, "")
        else:
            open_[k] = (LO, HI, edge[n + k])
    while open_:
        keys = list(open_)
        grids = {k: np.linspace(open_[k][0], open_[k][1], POINTS + 2)[1:-1] for k in keys}
        res = _verdicts(system, [events(specs[k], float(tc)) for k in keys for tc in grids[k]])
        for j, k in enumerate(keys):
            lo, hi, v_hi = open_[k]
            for tc, v in zip(grids[k], res[j * POINTS:(j + 1) * POINTS]):
                if v != "stable":
                    hi, v_hi = float(tc), v
                    break
                lo = float(tc)
            if hi - lo <= TOL:
                out[k] = (round(lo, 6), v_hi)
                del open_[k]
            else:
                open_[k] = (lo, hi, v_hi)
    return _check_monotonic(system, specs, out, events)


def _check_monotonic(system, specs, out, events):
    """Mark ``nan`` (``non-monotonic``) where the verdict is not monotonic in the clearing time.

    Checked: a finite CCT ``c`` must be stable at the :data:`CHECK_RATIOS` below 1 (times c)
    and unstable at those above (within :data:`HI`); CCT 0 unstable, CCT inf stable at every
    clearing time of :data:`CHECK_ABSOLUTE`. (Typically an island without frequency control whose speed ends
    near the verdict's band at :data:`T_END` for some clearing times and not for others.)
    """
    checks = []
    for k, (cct, _) in enumerate(out):
        if math.isinf(cct) or cct == 0.0:
            checks += [(k, tc, math.isinf(cct)) for tc in CHECK_ABSOLUTE]
        else:
            checks += [(k, round(q * cct, 6), q < 1.0) for q in CHECK_RATIOS if LO <= q * cct <= HI]
    res = _verdicts(system, [events(specs[k], tc) for k, tc, _ in checks])
    out = list(out)
    for (k, _, want_stable), v in zip(checks, res):
        if (v == "stable") != want_stable:
            out[k] = (math.nan, "non-monotonic")
    return out


def compute_cct_table(case: str, progress=print) -> list:
    """All rows of the calibration table of ``case`` (see the module docstring)."""
    locs = fault_locations(case)
    buses = load_buses(case)
    rows = []

    def add(op, code, r, a, b, mode, value):
        rows.append({"load_scale": op[0], "dispatch_scale": op[1], "substation_x_scale": op[2], "code": code,
                     "r": r, "a": a, "b": b, "mode": mode, "cct_s": value[0], "verdict_above": value[1]})

    for i, op in enumerate(OPERATING_POINTS[case]):
        system = system_for(case, *op)
        specs = [(a, b, m, 0, 0.0) for a, b in locs for m in MODES]
        if op == NOMINAL:
            specs += [(a, b, m, c, 0.0) for c in (1, 2, 3) for a, b in locs for m in MODES]
            specs += [(a, b, m, 0, r) for r in R_LEVELS for a, b in locs for m in MODES]
        for (a, b, m, c, r), value in zip(specs, batched_cct(system, specs)):
            add(op, c, r, a, b, m, value)
        net = system.net
        losses = [(4, a, b) for a, b in locs] + [(5, bus, "") for bus in buses]
        ver = _verdicts(system, [pst_disturbance(net, c, a, b if c == 4 else None, T_FAULT) for c, a, b in losses])
        for (c, a, b), v in zip(losses, ver):
            add(op, c, 0.0, a, b, "", (math.inf, "") if v == "stable" else (0.0, v))
        if progress:
            progress(f"{case}: operating point {i + 1}/{len(OPERATING_POINTS[case])} {op} done")
    return rows


def _fmt(v) -> str:
    if isinstance(v, float):
        return "inf" if math.isinf(v) else "nan" if math.isnan(v) else repr(round(v, 6))
    return str(v)


def write_cct_table(case: str, rows, path=None, command="") -> str:
    """Write ``rows`` atomically (``dgenv.atomic``) as ``cct_<case>.csv``; returns the path."""
    path = path or table_path(case)
    buf = io.StringIO()
    buf.write(f"# dgenv CCT calibration table of {case}: {command}; t_fault {T_FAULT} s, t_end {T_END} s, "
              f"clearing {LO}-{HI} s, tol {TOL} s\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for row in rows:
        w.writerow([_fmt(row[c]) for c in COLUMNS])
    write_text_atomic(path, buf.getvalue())
    return path


def _bus(text: str):
    try:
        return int(text)
    except ValueError:
        return text


class CctTable:
    """The calibration table of one case, indexed for the samplers."""

    def __init__(self, case: str, rows):
        self.case = case
        self.rows = {}
        for row in rows:
            key = (row["load_scale"], row["dispatch_scale"], row["substation_x_scale"], row["code"], row["r"],
                   row["a"], row["b"], row["mode"])
            self.rows[key] = (row["cct_s"], row["verdict_above"])

    def get(self, op, code, r, a, b, mode):
        """``(cct_s, verdict_above)`` as tabulated, or None."""
        return self.rows.get((*op, code, r, a, b, mode))

    def estimate(self, op, a, b, mode, code=0, r=0.0):
        """``(cct_s, rule)``: the CCT of a fault at ``op``, or None where it cannot be told.

        ``rule`` is ``"table"`` for a tabulated value (every bolted three-phase fault; every
        code at the nominal point) and ``"scaled"`` otherwise: the nominal-point CCT of that
        code and resistance times the ratio of the bolted three-phase CCTs at ``op`` and at the
        nominal point (``inf`` stays ``inf``; ``0`` at ``op`` stays ``0``: the trip islands the
        DGs whatever the fault). A ratio of 0 or inf against a finite value gives None.
        """
        hit = self.get(op, code, r, a, b, mode)
        if hit is not None:
            return None if math.isnan(hit[0]) else (hit[0], "table")
        base = self.get(NOMINAL, code, r, a, b, mode)
        c0_op, c0_nom = self.get(op, 0, 0.0, a, b, mode), self.get(NOMINAL, 0, 0.0, a, b, mode)
        if base is None or c0_op is None or c0_nom is None:
            return None
        cb, c_op, c_nom = base[0], c0_op[0], c0_nom[0]
        if math.isnan(cb) or math.isnan(c_op) or math.isnan(c_nom):
            return None
        if c_op == 0.0:
            return 0.0, "scaled"
        if math.isinf(cb):
            return math.inf, "scaled"
        if 0.0 < c_op < math.inf and 0.0 < c_nom < math.inf and cb > 0.0:
            return round(cb * c_op / c_nom, 6), "scaled"
        return None

    def loss_stable(self, op, code, a, b=""):
        """True when the permanent loss (code 4: line a-b; 5: load at a) is survived at ``op``."""
        hit = self.get(op, code, 0.0, a, b if code == 4 else "", "")
        if hit is None:
            raise ValueError(f"CCT table of {self.case}: no code-{code} row for {a}-{b} at operating point {op}")
        return math.isinf(hit[0])


def read_cct_table(path: str, case: str) -> CctTable:
    """Parse a calibration table; a malformed file raises ValueError naming the file and field."""
    with open(path, encoding="utf-8") as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    reader = csv.DictReader(lines)
    if tuple(reader.fieldnames or ()) != COLUMNS:
        raise ValueError(f"{path}: header must be {','.join(COLUMNS)}, got {reader.fieldnames}")
    rows = []
    for n, rec in enumerate(reader, start=2):
        try:
            row = {k: float(rec[k]) for k in ("load_scale", "dispatch_scale", "substation_x_scale", "r", "cct_s")}
            row["code"] = int(rec["code"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: row {n}: bad number ({exc})") from None
        row.update(a=_bus(rec["a"]), b=_bus(rec["b"]) if rec["b"] else "", mode=rec["mode"],
                   verdict_above=rec["verdict_above"])
        if row["mode"] not in MODES + ("",):
            raise ValueError(f"{path}: row {n}: mode must be trip, keep or empty, got {row['mode']!r}")
        rows.append(row)
    return CctTable(case, rows)


@lru_cache(maxsize=8)
def cct_table(case: str) -> CctTable:
    """The shipped calibration table of ``case`` (cached)."""
    path = table_path(case)
    if not os.path.exists(path):
        raise ValueError(f"case {case!r}: no CCT calibration table {path} (calibrated cases: "
                         f"{sorted(OPERATING_POINTS)}; write it with python -m dgenv.scenario_sets --case "
                         f"{case} --cct)")
    return read_cct_table(path, case)
