"""The dissertation's own disturbances as scenario sets: Table 4.8, sections 4.4.1, 4.4.2, chapter 5.

- ``table-4.8`` (``ieee37_3mt``): the 14 evaluation faults A-N of Tables 4.8/4.9 (section 4.5),
  read from ``table_4_8_4_9.csv`` (a transcription of the dissertation's Tables 4.8 and 4.9).
  Each fault is a bolted three-phase fault at the first-named bus of its line (L12 = line 1-2
  at bus 1), on at :data:`T_ON` and cleared after the printed time, with the line kept
  (``table-4.8``) or opened (``table-4.8-trip``). ``missing_controllers`` lists the DGs whose
  ``lcaN_found`` is "no" (LCA1..3 = MT1..MT3, the case's machines in order). The "+10 %" load
  change is a step of every load to 1.1 x at :data:`T_ON` (the fault instant; fault A has no
  fault and the step alone), not a pre-fault operating point: Table 4.9 gives fault A, which has
  nothing but the load change, a non-zero J_LCA (7.6e-6, 2.7e-4, 5.9e-5) and no LES, so the
  change happens inside the simulated window; a different pre-fault point alone would leave
  the system at rest (J = 0). Table 4.9's J_LCA and LES are kept in ``meta``.
- ``section-4.4.1`` (``ieee37_2mt``): three-phase faults near bus 30 (line 30-31), bus 1 (1-2)
  and bus 10 (10-11), printed on at 0.1 s and cleared at 0.2 s, 0.15 s and 0.15 s;
  ``section-4.4.2`` (``ieee37_3mt``): near buses 1, 4 and 8 (lines 1-2, 4-5, 8-9), 0.1-0.2 s;
  ``chapter-5`` (``aens``): near bus 1 (line 1-2) and bus 3 (line 3-4), 0.1-0.2 s. Each fault
  at its printed clearing time (``meta["paper"] = True``) and a few others, both clearing
  modes, and both MAS cases of the sections: every DG without a stored controller
  ("no suitable controller in the database") and every DG with one ("classified and adapted").

Every scenario is tagged with its severity band against the case's CCT table at the nominal
operating point, like the sampled sets.
"""

from __future__ import annotations

import csv
import math
import os

from ..cases.profiles import named_set_case
from ..scenarios import Scenario, fault, load_step
from .calibration import NOMINAL, cct_table, package_dir
from .sampling import dg_ids, expected_open_loop, severity_band

T_ON = 0.1   # s, every fault of the dissertation starts at t = 0.1 s
TABLE_CSV = "table_4_8_4_9.csv"
#: name -> (case, ((line a-b, printed clearing duration s), ...), durations s); the case is the
#: profile that ships the set (``CaseProfile.named_sets``, :func:`dgenv.cases.profiles.named_set_case`)
SECTION_FAULTS = {name: (named_set_case(name), faults, durations) for name, faults, durations in (
    ("section-4.4.1", (((30, 31), 0.10), ((1, 2), 0.05), ((10, 11), 0.05)), (0.05, 0.10, 0.15, 0.20)),
    ("section-4.4.2", (((1, 2), 0.10), ((4, 5), 0.10), ((8, 9), 0.10)), (0.10, 0.15, 0.20)),
    ("chapter-5", (((1, 2), 0.10), ((3, 4), 0.10)), (0.02, 0.05, 0.10, 0.15, 0.20)),
)}


def _tags_meta(case, a, b, mode, duration):
    est = cct_table(case).estimate(NOMINAL, a, b, mode)
    cct = est[0]
    meta = {"cct_s": "inf" if math.isinf(cct) else cct, "cct_rule": est[1]}
    if 0.0 < cct < math.inf:
        meta["cct_ratio"] = round(duration / cct, 3)
    band = severity_band(duration, cct)
    meta["open_loop"] = expected_open_loop(band, meta.get("cct_ratio"))
    return (band, "nominal-point"), meta


def read_table_4_8(path=None) -> list:
    """Rows of Tables 4.8/4.9 as dicts (the csv's columns, strings)."""
    path = path or os.path.join(package_dir(), TABLE_CSV)
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if len(rows) != 14:
        raise ValueError(f"{path}: expected the 14 faults A-N of Table 4.8, got {len(rows)} rows")
    return rows


def table_4_8(mode: str = "keep", load_change: str = "step", case: str | None = None) -> tuple:
    """The 14 scenarios A-N of Table 4.8 (see the module docstring), on ``case`` (default: the
    case that ships the set, ``ieee37_3mt``).

    ``load_change="step"`` (the frozen sets) steps every load by the printed percentage at
    :data:`T_ON`; ``"operating-point"`` is the other reading: the pre-fault load level itself
    (``Scenario.load_scale``), with no step (fault A is then undisturbed).
    """
    if mode not in ("keep", "trip"):
        raise ValueError(f"mode: must be 'keep' or 'trip', got {mode!r}")
    if load_change not in ("step", "operating-point"):
        raise ValueError(f"load_change: must be 'step' or 'operating-point', got {load_change!r}")
    name = "table-4.8" if mode == "keep" else "table-4.8-trip"
    case = named_set_case(name) if case is None else case
    dgs = dg_ids(case)
    out = []
    for row in read_table_4_8():
        pct = float(row["load_change_pct"])
        dist, load_scale = [], 1.0
        if pct and load_change == "step":
            dist.append(load_step(T_ON, round(1.0 + pct / 100.0, 6)))
        elif pct:
            load_scale = round(1.0 + pct / 100.0, 6)
        tags, meta = ("stable", "nominal-point", "load-step-only"), {"open_loop": "stable"}
        if row["line"]:
            a, b = (int(x) for x in row["line"].split("-"))
            duration = float(row["clearing_ms"]) / 1000.0
            dist.append(fault(a, b, T_ON, round(T_ON + duration, 6), mode, code=0))
            tags, meta = _tags_meta(case, a, b, mode, duration)
        missing = tuple(g for k, g in enumerate(dgs) if row[f"lca{k + 1}_found"].strip().lower() == "no")
        meta.update({"table": "4.8", "fault": row["fault"], "load_change_pct": pct, "load_change": load_change,
                     "mode": mode, "paper_j_lca": [float(row[f"j_lca{k + 1}"]) for k in range(len(dgs))],
                     "paper_les": [row[f"les_lca{k + 1}"] for k in range(len(dgs))]})
        out.append(Scenario(f"{case}/{name}/{row['fault']}", case, tuple(dist), load_scale=load_scale,
                            missing_controllers=missing, tags=tags, meta=meta))
    return tuple(out)


def section_set(name: str) -> tuple:
    """Scenarios of ``section-4.4.1``, ``section-4.4.2`` or ``chapter-5`` (module docstring)."""
    if name not in SECTION_FAULTS:
        raise ValueError(f"section set: unknown name {name!r} (known: {sorted(SECTION_FAULTS)})")
    case, faults, durations = SECTION_FAULTS[name]
    dgs = tuple(dg_ids(case))
    out = []
    for (a, b), printed in faults:
        for duration in sorted(set(durations) | {printed}):
            for mode in ("keep", "trip"):
                for db, missing in (("found", ()), ("missing", dgs)):
                    tags, meta = _tags_meta(case, a, b, mode, duration)
                    meta.update({"paper": duration == printed, "database": db, "mode": mode})
                    sid = f"{case}/{name}/{a}-{b}/{round(duration * 1000):d}ms/{mode}/{db}"
                    out.append(Scenario(sid, case, (fault(a, b, T_ON, round(T_ON + duration, 6), mode),),
                                        missing_controllers=missing, tags=tags, meta=meta))
    return tuple(out)
