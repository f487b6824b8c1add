"""Controller settings of the agents: the discrete settings tables and the continuous bounds.

Each agent (a DG) owns one controller the environments act on:

- a microturbine or gas-turbine generator (GENROU): its stabiliser, model ``IEEEST``;
- a fuel cell (SOFC): the PI gains of its power conditioning unit, model ``SOFC``
  (``kp_p``, ``ki_p``: power loop on the inverter angle; ``kp_v``, ``ki_v``: voltage loop on the
  modulation index; ``dgenv/sim/models/sofc.py``).

**Discrete mode.** A :class:`SettingsTable` lists ``K`` settings per agent (the same ``K`` for
every agent, so that the agents' action spaces are equal). A setting is a set of parameter
values of the agent's controller. The default table (:func:`default_settings`) has ``K = 5``:

=====  ==========================  ==========================================================
index  IEEEST (MT / GT agents)     SOFC agents
=====  ==========================  ==========================================================
0      PSS off (``u = 0``)         slow: the case's four gains x 0.5
1      the case's own PSS          the case's own gains
2      Ks 2, gamma 4, sigma 10     fast power loop: kp_p, ki_p x 2
3      Ks 1, gamma 2, sigma 6      fast voltage loop: kp_v, ki_v x 2
4      Ks 10, gamma 0.1, sigma 12  fast both loops: all four x 2
=====  ==========================  ==========================================================

The IEEEST rows 2-4 use the three-parameter form of dissertation section 4.3.2
(:func:`dgenv.sim.models.ieeest.from_ks_gamma_sigma`: both lead-lags equal, ``T1 = gamma T2``,
``T2 = 1 / (sigma sqrt(gamma))``, washout ``T5 = T6`` = the case's own), inside the bounds of
Tables 4.5/4.6 for gamma and sigma and inside :data:`dgenv.baselines.gpso.PSS_BOUNDS` for Ks.
They are illustrative, not optimised: every one is small-signal stable in all four cases
(smallest damping ratio of the 0.1-20 Hz modes 0.06-0.29, ``docs/environments.md``). A user table,
or one built from a GPSO design, replaces them (:func:`load_settings`).

**Continuous mode.** The agent's parameters scaled to ``[-1, 1]`` (:data:`CONTINUOUS_BOUNDS`):
IEEEST ``(Ks, gamma, sigma)`` with the washout fixed; SOFC ``(kp_p, ki_p, kp_v, ki_v)``.

Settings file (JSON)::

    {"format": "dgenv-settings", "case": "ieee37_3mt",
     "agents": {"MT1": [{"name": "off", "IEEEST": {"u": 0}},
                        {"name": "tuned", "IEEEST": {"KS": 1.5, "T1": 0.3, "T2": 0.05}},
                        {"name": "3-par", "IEEEST": {"Ks": 2, "gamma": 4, "sigma": 10}}], ...}}

An entry names its controller model and the fields it changes; the others keep the case's
values. A GPSO design file (``format: dgenv-design``, :mod:`dgenv.baselines.gpso`) is also
accepted: its settings become one more row appended to the default table of every agent it
designs (the other agents get their case setting in that row).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from ..baselines.gpso import PSS_BOUNDS
from ..sim import layout as L
from ..sim.models import by_group
from ..sim.models.ieeest import from_ks_gamma_sigma

N_DEFAULT = 5
PSS_DESIGNS = ((2.0, 4.0, 10.0), (1.0, 2.0, 6.0), (10.0, 0.1, 12.0))   # (Ks, gamma, sigma rad/s)
SOFC_GAINS = ("kp_p", "ki_p", "kp_v", "ki_v")
SOFC_SCALES = ((0.5, 0.5, 0.5, 0.5), (1.0, 1.0, 1.0, 1.0), (2.0, 2.0, 1.0, 1.0), (1.0, 1.0, 2.0, 2.0),
               (2.0, 2.0, 2.0, 2.0))
SOFC_NAMES = ("slow (gains x 0.5)", "case gains", "fast power loop", "fast voltage loop", "fast both loops")
# (name, low, high) per continuous channel
CONTINUOUS_BOUNDS = {
    "IEEEST": (("Ks", *PSS_BOUNDS["KS"]), ("gamma", *PSS_BOUNDS["GAMMA"]), ("sigma", *PSS_BOUNDS["SIGMA"])),
    "SOFC": (("kp_p", 0.0, 1.0), ("ki_p", 0.2, 10.0), ("kp_v", 0.0, 1.0), ("ki_v", 0.2, 10.0)),
}
_IEEEST_FIELDS = ("T1", "T2", "T3", "T4", "T5", "T6", "KS", "LSMAX", "LSMIN", "VCU", "VCL", "u")
_THREE_PAR = ("Ks", "gamma", "sigma")


@dataclass(frozen=True)
class Setting:
    """One controller setting: a name and the parameter row it writes.

    ``row`` is the full parameter row of the agent's controller in the simulator's layout
    (``dgenv.sim.layout``): an IEEEST row (``N_PSS`` values) or the four SOFC gains.
    """

    name: str
    row: tuple


class SettingsTable:
    """``K`` settings for every agent of a case (see the module docstring).

    ``table[agent]`` is the list of :class:`Setting`; ``model[agent]`` is ``"IEEEST"`` or
    ``"SOFC"``; ``source`` says where the table came from.
    """

    def __init__(self, case: str, model: dict, table: dict, source: str):
        ks = {len(v) for v in table.values()}
        if len(ks) != 1:
            raise ValueError(f"settings: every agent needs the same number of settings, got "
                             f"{ {a: len(v) for a, v in table.items()} }")
        self.case, self.model, self.table, self.source = case, dict(model), dict(table), source
        self.k = ks.pop()
        if self.k < 1:
            raise ValueError("settings: at least one setting per agent is needed")
        self.rows = {a: np.array([s.row for s in v], dtype=float) for a, v in self.table.items()}

    def names(self, agent) -> list:
        return [s.name for s in self.table[agent]]

    def to_dict(self) -> dict:
        """JSON form (full rows, as :func:`load_settings` reads back)."""
        out = {}
        for a, settings in self.table.items():
            out[a] = [{"name": s.name, self.model[a]: _row_fields(self.model[a], s.row)} for s in settings]
        return {"format": "dgenv-settings", "case": self.case, "agents": out}


def _row_fields(model: str, row) -> dict:
    if model == "SOFC":
        return dict(zip(SOFC_GAINS, map(float, row)))
    cols = L.COLUMNS["IEEEST"]
    return {f: float(row[cols[f]]) for f in _IEEEST_FIELDS}


def agent_controllers(system) -> dict:
    """``{agent: (model, controller idx, machine slot)}`` for the DGs of a dynamic system.

    Agents are the synchronous generators with an IEEEST and the fuel cells, in machine-slot
    order (induction motors and machines without a controller are not agents).
    """
    case = system.case
    out = {}
    pss_of = {}
    exciters = {r["idx"]: r["syn"] for m in by_group("exciter") for r in case.records(m)}
    for r in case.records("IEEEST"):
        pss_of[exciters.get(r["avr"])] = r["idx"]
    for g, gid in enumerate(system.gen_ids):
        kind = system.mach[g, L.M_KIND]
        if kind == L.MACH_SOFC:
            out[gid] = ("SOFC", gid, g)
        elif g < system.n_sync and gid in pss_of:
            out[gid] = ("IEEEST", pss_of[gid], g)
    if not out:
        raise ValueError(f"case {case.name}: no DG with a stabiliser or a fuel cell, so no agent")
    return out


def _check_pss_row(agent, name, row):
    p, c = row, L.COLUMNS["IEEEST"]
    bad = None
    if p[c["T6"]] <= 0:
        bad = "T6 must be > 0"
    elif min(p[c["T1"]], p[c["T2"]], p[c["T3"]], p[c["T4"]], p[c["T5"]]) < 0:
        bad = "time constants must be >= 0"
    elif (p[c["T2"]] == 0 and p[c["T1"]] != 0) or (p[c["T4"]] == 0 and p[c["T3"]] != 0):
        bad = "a lead-lag with zero lag time constant needs a zero lead time constant"
    elif p[c["LSMIN"]] >= p[c["LSMAX"]]:
        bad = "LSMIN must be < LSMAX"
    elif p[c["u"]] not in (0.0, 1.0):
        bad = "u must be 0 or 1"
    elif not np.all(np.isfinite(p)):
        bad = "values must be finite"
    if bad:
        raise ValueError(f"settings[{agent!r}][{name!r}] (IEEEST): {bad}")


def _pss_row(base_row, fields: dict, agent, name) -> tuple:
    row = np.array(base_row, dtype=float)
    fields = dict(fields)
    three = {k: fields.pop(k) for k in _THREE_PAR if k in fields}
    if three:
        if len(three) != 3:
            raise ValueError(f"settings[{agent!r}][{name!r}]: the three-parameter form needs Ks, gamma and sigma, "
                             f"got {sorted(three)}")
        tw = fields.pop("TW", row[L.COLUMNS["IEEEST"]["T6"]])
        for f, v in from_ks_gamma_sigma(three["Ks"], three["gamma"], three["sigma"], tw).items():
            fields.setdefault(f, v)
        fields.setdefault("u", 1.0)
    if "TW" in fields:
        tw = fields.pop("TW")
        fields["T5"], fields["T6"] = tw, tw
    cols = L.COLUMNS["IEEEST"]
    for f, v in fields.items():
        if f not in cols:
            raise ValueError(f"settings[{agent!r}][{name!r}]: IEEEST has no field {f!r} "
                             f"(fields: {sorted(cols)}, or Ks/gamma/sigma[/TW])")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"settings[{agent!r}][{name!r}].{f}: must be a finite number, got {v!r}")
        row[cols[f]] = float(v)
    _check_pss_row(agent, name, row)
    return tuple(row)


def _sofc_row(base_row, fields: dict, agent, name) -> tuple:
    vals = dict(zip(SOFC_GAINS, base_row))
    for f, v in fields.items():
        if f not in vals:
            raise ValueError(f"settings[{agent!r}][{name!r}]: SOFC settings hold {SOFC_GAINS}, got field {f!r}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"settings[{agent!r}][{name!r}].{f}: must be a finite number >= 0, got {v!r}")
        vals[f] = float(v)
    return tuple(vals[f] for f in SOFC_GAINS)


def base_rows(system, agents: dict) -> dict:
    """The case's own controller row of every agent (IEEEST row or the four SOFC gains)."""
    out = {}
    for a, (model, _, g) in agents.items():
        if model == "IEEEST":
            out[a] = tuple(system.pss[g])
        else:
            cols = L.COLUMNS["SOFC"]
            out[a] = tuple(system.mach[g, cols[f]] for f in SOFC_GAINS)
    return out


def default_settings(system) -> SettingsTable:
    """The documented default table (module docstring) for the agents of ``system``."""
    agents = agent_controllers(system)
    base = base_rows(system, agents)
    table, model = {}, {}
    for a, (m, _, _) in agents.items():
        model[a] = m
        if m == "IEEEST":
            rows = [Setting("PSS off", _pss_row(base[a], {"u": 0.0}, a, "PSS off")),
                    Setting("case PSS", _pss_row(base[a], {"u": 1.0}, a, "case PSS"))]
            for ks, gamma, sigma in PSS_DESIGNS:
                name = f"Ks {ks:g}, gamma {gamma:g}, sigma {sigma:g}"
                rows.append(Setting(name, _pss_row(base[a], {"Ks": ks, "gamma": gamma, "sigma": sigma}, a, name)))
        else:
            rows = [Setting(n, tuple(float(b * s) for b, s in zip(base[a], sc)))
                    for n, sc in zip(SOFC_NAMES, SOFC_SCALES)]
        table[a] = rows
    return SettingsTable(system.case.name, model, table, "default")


def load_settings(source, system) -> SettingsTable:
    """A :class:`SettingsTable` from a settings or GPSO design file (path) or its dict.

    Errors name the agent, the setting and the field. A settings file must name the case of
    ``system`` and list every agent.
    """
    if isinstance(source, SettingsTable):
        return source
    origin = "settings"
    if isinstance(source, (str, os.PathLike)):
        origin = os.fspath(source)
        with open(source) as fh:
            source = json.load(fh)
    if not isinstance(source, dict):
        raise ValueError(f"settings: expected a dict, a SettingsTable or a JSON file path, got {type(source).__name__}")
    case_name = system.case.name.split("@")[0]
    fmt = source.get("format")
    if source.get("case") is not None and str(source["case"]).split("@")[0] != case_name:
        raise ValueError(f"{origin}: written for case {source['case']!r}, this environment runs {case_name!r}")
    agents = agent_controllers(system)
    base = base_rows(system, agents)
    if fmt == "dgenv-design":
        return _from_design(source, system, agents, base, origin)
    if fmt != "dgenv-settings":
        raise ValueError(f"{origin}: field 'format' must be 'dgenv-settings' or 'dgenv-design', got {fmt!r}")
    per = source.get("agents")
    if not isinstance(per, dict):
        raise ValueError(f"{origin}: field 'agents' must be an object {{agent: [settings]}}")
    missing = [a for a in agents if a not in per]
    unknown = [a for a in per if a not in agents]
    if missing or unknown:
        raise ValueError(f"{origin}: agents must be exactly {list(agents)}; missing {missing}, unknown {unknown}")
    table, model = {}, {}
    for a, (m, _, _) in agents.items():
        model[a] = m
        entries = per[a]
        if not isinstance(entries, list) or not entries:
            raise ValueError(f"{origin}: agents[{a!r}] must be a non-empty list of settings")
        rows = []
        for k, e in enumerate(entries):
            if not isinstance(e, dict):
                raise ValueError(f"{origin}: agents[{a!r}][{k}] must be an object")
            name = str(e.get("name", f"setting {k}"))
            extra = set(e) - {"name", m}
            if extra:
                raise ValueError(f"settings[{a!r}][{name!r}]: agent {a} has a {m} controller; unexpected keys "
                                 f"{sorted(extra)}")
            fields = e.get(m, {})
            if not isinstance(fields, dict):
                raise ValueError(f"settings[{a!r}][{name!r}].{m}: must be an object of field values")
            build = _pss_row if m == "IEEEST" else _sofc_row
            rows.append(Setting(name, build(base[a], fields, a, name)))
        table[a] = rows
    return SettingsTable(system.case.name, model, table, origin)


def _from_design(d, system, agents, base, origin) -> SettingsTable:
    settings = d.get("settings")
    if not isinstance(settings, dict):
        raise ValueError(f"{origin}: a design file needs a 'settings' object")
    table = default_settings(system)
    by_idx = {(m, idx): a for a, (m, idx, _) in agents.items()}
    extra = {a: None for a in agents}
    for m, per in settings.items():
        for idx, fields in per.items():
            a = by_idx.get((m, idx))
            if a is None:
                continue
            build = _pss_row if m == "IEEEST" else _sofc_row
            extra[a] = build(base[a], dict(fields), a, "GPSO design")
    if all(v is None for v in extra.values()):
        raise ValueError(f"{origin}: the design sets no controller of this environment's agents {list(agents)}")
    rows = {a: list(table.table[a]) + [Setting("GPSO design" if extra[a] is not None else "case setting",
                                               extra[a] if extra[a] is not None else table.table[a][1].row)]
            for a in agents}
    return SettingsTable(system.case.name, table.model, rows, origin)
