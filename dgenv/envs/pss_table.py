"""The v1 stabiliser table: PSS off, the case's PSS and the GPSO designs of the shipped database.

Where the case has a shipped controller database (``dgenv/data/controller_db_<case>.json``, named
by the case's profile, :data:`dgenv.cases.profiles.PROFILES`; :mod:`dgenv.baselines.controller_db`:
one GPSO design per fault class, dissertation section 4.4 and Appendix E), each agent's table is

====== ==============================================================================
row    setting
====== ==============================================================================
0      PSS off (``u = 0``)
1      the case's own PSS
2..    ``n`` of the agent's own distinct database designs (KS, T1-T4; the washout stays
       the case's), spread over their range of gains: sorted by ``KS``, the designs at
       ``round(linspace(0, m - 1, n))`` of the ``m`` distinct ones
====== ==============================================================================

with ``n = min(MAX_DESIGNS, the smallest m over the agents)`` so that every agent has the same
number of rows (3 on ``ieee37_3mt``, 6 on ``ieee37_2mt`` and ``aens``). A design equal to the
case's PSS is not counted twice. A case without a database (``ieee37_mt_sofc``) and the fuel
cell's PI gains use the default table of :mod:`dgenv.envs.settings`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cases.profiles import PROFILES
from ..sim import layout as L
from .settings import Setting, SettingsTable, _pss_row, agent_controllers, base_rows, default_settings

MAX_DESIGNS = 6
DATA_DIR = Path(__file__).resolve().parent.parent / "data"
_DESIGN_FIELDS = ("KS", "T1", "T2", "T3", "T4")


def database_path(case: str) -> Path:
    """The shipped controller database of ``case`` (it may not exist): the profile's
    ``controller_db``, else ``controller_db_<case>.json``."""
    name = case.split('@')[0]
    db = PROFILES[name].controller_db if name in PROFILES else None
    return DATA_DIR / (db or f"controller_db_{name}.json")


def _designs(db, agent, base_row) -> list:
    """The distinct designs of ``agent`` in ``db``, sorted by KS, without the case's own PSS."""
    cols = L.COLUMNS["IEEEST"]
    seen, out = set(), []
    own = tuple(round(float(base_row[cols[f]]), 12) for f in _DESIGN_FIELDS)
    for key in db.keys():
        fields = (db.entries[key].get("gens") or {}).get(agent)
        if not fields:
            continue
        sig = tuple(round(float(fields.get(f, base_row[cols[f]])), 12) for f in _DESIGN_FIELDS)
        if sig in seen or sig == own:
            continue
        seen.add(sig)
        out.append((sig[0], key, {f: float(v) for f, v in fields.items() if f in cols}))
    out.sort(key=lambda d: (d[0], d[1]))
    return out


def v1_settings(system) -> SettingsTable:
    """The v1 settings table of ``system``'s agents (module docstring)."""
    from ..baselines.controller_db import ControllerDB

    path = database_path(system.case.name)
    agents = agent_controllers(system)
    if not path.exists() or any(m != "IEEEST" for m, _, _ in agents.values()):
        return default_settings(system)
    db = ControllerDB.load(path, case=system.case.name.split("@")[0])
    base = base_rows(system, agents)
    designs = {a: _designs(db, a, np.asarray(base[a])) for a in agents}
    n = min(MAX_DESIGNS, min(len(d) for d in designs.values()))
    if n == 0:
        return default_settings(system)
    table = {}
    for a in agents:
        rows = [Setting("PSS off", _pss_row(base[a], {"u": 0.0}, a, "PSS off")),
                Setting("case PSS", _pss_row(base[a], {"u": 1.0}, a, "case PSS"))]
        d = designs[a]
        for k in np.round(np.linspace(0, len(d) - 1, n)).astype(int):
            ks, key, fields = d[k]
            name = f"GPSO {key} (KS {ks:.3g})"
            rows.append(Setting(name, _pss_row(base[a], {**fields, "u": 1.0}, a, name)))
        table[a] = rows
    return SettingsTable(system.case.name, {a: "IEEEST" for a in agents}, table, f"v1: {path.name}")
