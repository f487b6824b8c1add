"""The out-of-distribution test set ``test-ood``: fault locations no train or val scenario uses,
half of them at operating points outside the range train is drawn from.

**New fault locations.** Every fault location of the drawn sets is a line ``a-b`` with the
fault at its first-named bus ``a`` (:func:`~dgenv.scenario_sets.calibration.fault_locations`),
and train/val use all of them. ``test-ood`` faults the *other* end: bus ``b`` of a location
whose ``b`` is no location's first-named bus: on the radial feeders their 15 leaf buses (bus
13 also carries a DG's transformer in ieee37_2mt and ieee37_mt_sofc), on the ship only buses 4
and 14, the far ends of the port and starboard lines. In the scenario data such a fault is
``fault(b, a, ...)``: the simulator faults the first-named bus and finds the line in either
orientation, so ``trip`` opens the same line.
:func:`ood_locations` lists them; no bus of them is a fault bus of any train or val scenario.

**Operating points.** :data:`OOD_POINTS`: each outside the calibrated grid
(:data:`~dgenv.scenario_sets.calibration.OPERATING_POINTS`) in at least one coordinate: load
0.6 / 1.4, dispatch 0.6 (and 1.25 on ieee37_3mt, whose MTs run at 78 % of their turbines;
the other feeders' MT cannot go above 1.05), substation impedance 4 x, one combined stress;
the ship (no substation, both turbines within 59 kW) only below: load 0.6 / 0.7, dispatch
0.6 / 0.8. :data:`IN_RANGE_POINTS`: the nominal point and two grid points. Both are read from
the case profiles (:data:`dgenv.cases.profiles.PROFILES`).

**Calibration.** ``cct_<case>__ood.csv`` (:func:`compute_ood_cct_table`, command
``python -m dgenv.scenario_sets --case CASE --cct-ood``): the same bisection and monotonicity
check as the case's table (:func:`~dgenv.scenario_sets.calibration.batched_cct`), restricted
to the new locations: at every point of :data:`IN_RANGE_POINTS` and :data:`OOD_POINTS`, both
clearing modes, bolted faults of codes 0-3 and three-phase faults through each resistance of
:data:`~dgenv.scenario_sets.calibration.R_LEVELS`. Every CCT the set uses is thus tabulated
(``cct_rule`` ``table``): the scaling rule of the case tables is not needed.

**The draw** (:func:`draw_test_ood`): faults only (codes 0-3: a line or load loss has no end,
and train already has every one), severity bands in the exact proportions of the other sets,
:data:`OOD_SHARE` of each band at a point of :data:`OOD_POINTS`, the rest at
:data:`IN_RANGE_POINTS` (half of those at the nominal point), no repeat of physical content.
"""

from __future__ import annotations

import os
import time
import zlib
from functools import lru_cache

import numpy as np

from ..cases.profiles import PROFILES
from ..scenarios import system_for
from .calibration import (
    MODES,
    OPERATING_POINTS,
    R_LEVELS,
    batched_cct,
    fault_locations,
    package_dir,
    read_cct_table,
)
from .sampling import (
    BANDS,
    DEFAULT_BAND_WEIGHTS,
    DEFAULT_CODE_WEIGHTS,
    FAULT_R_SHARE,
    _band_counts,
    _shuffled,
    _Space,
    physical_key,
)

NAME = "test-ood"
SIZE = 100                        # scenarios per case
OOD_SHARE = 0.5                   # share of scenarios at an out-of-range operating point
IN_RANGE_NOMINAL_SHARE = 0.5      # share of the in-range scenarios at the nominal point
MISSING_SHARE = 0.2               # share with one DG lacking a stored controller (as the other sets)
CODES = (0, 1, 2, 3)              # faults only
MAX_REPEATS = 50                  # redraws of a slot whose physical content is already in the set
GROUPS = ("ood-point", "in-range-point")

#: ``(load_scale, dispatch_scale, substation_x_scale)`` outside the calibrated grid of each case
#: (the case profiles' ``ood_points``, :data:`dgenv.cases.profiles.PROFILES`)
OOD_POINTS = {case: p.ood_points for case, p in PROFILES.items() if p.ood_points}
#: grid points of :data:`~dgenv.scenario_sets.calibration.OPERATING_POINTS` used by test-ood
#: (the profiles' ``ood_in_range_points``)
IN_RANGE_POINTS = {case: p.ood_in_range_points for case, p in PROFILES.items() if p.ood_in_range_points}

RULE = (
    "Out-of-distribution test set. Fault locations: the far end b of every fault location a-b whose b is "
    "no location's first-named bus (Disturbance a = b, b = a: the fault sits at the first-named bus), so "
    "no fault bus is one of train's or val's. Faults only (codes 0-3, default code weights, 20 % of "
    "three-phase faults through a calibrated resistance, both modes even, 20 % with one DG lacking a "
    "stored controller). Severity bands 35/35/30 % exact against cct_<case>__ood.csv (same rule as the "
    "other sets); per band, 50 % (largest remainder) at an operating point outside the calibrated grid "
    "(tag ood-point), the rest at the nominal point (half of them) or one of two grid points (tag "
    "in-range-point). One random stream (seed = zlib.crc32('dgenv-scenario-sets/<case>/test-ood/"
    "v<sets_version>')) shuffles the band/group slots and draws each; a repeat of physical content is "
    "redrawn.")


def ood_table_path(case: str, directory=None) -> str:
    """Path of the OOD calibration table ``cct_<case>__ood.csv`` (package directory by default)."""
    return os.path.join(directory or package_dir(), f"cct_{case}__ood.csv")


def _check_case(case: str) -> None:
    if case not in OOD_POINTS:
        raise ValueError(f"case: {case!r} has no test-ood set (cases: {', '.join(OOD_POINTS)})")


def ood_locations(case: str) -> list:
    """``(bus, other)`` of each new fault location: a fault at ``bus``, the far end of line ``other-bus``.

    ``bus`` is the second-named end of a fault location of :func:`fault_locations` and is no
    location's first-named bus, so no train, val or test fault sits there.
    """
    _check_case(case)
    locs = fault_locations(case)
    firsts = {a for a, _ in locs}
    return [(b, a) for a, b in locs if b not in firsts]


def table_points(case: str) -> tuple:
    """The operating points of the OOD calibration table: in-range points first, then the OOD ones."""
    _check_case(case)
    return tuple(IN_RANGE_POINTS[case]) + tuple(OOD_POINTS[case])


def _specs(locs) -> list:
    """``(a, b, mode, code, r)`` bisected at every point: bolted faults of codes 0-3, and code 0
    through each resistance of :data:`R_LEVELS` (pu)."""
    specs = [(a, b, m, c, 0.0) for c in CODES for a, b in locs for m in MODES]
    return specs + [(a, b, m, 0, r) for r in R_LEVELS for a, b in locs for m in MODES]


def compute_ood_cct_table(case: str, progress=print) -> list:
    """Rows (the columns of :data:`~dgenv.scenario_sets.calibration.COLUMNS`) of ``cct_<case>__ood.csv``.

    Simulates: about a minute per case on two cores. ``progress`` gets one line per point
    with the elapsed wall time (s).
    """
    locs = ood_locations(case)
    rows, start, specs = [], time.perf_counter(), _specs(locs)
    for i, op in enumerate(table_points(case)):
        for (a, b, mode, code, r), (cct, above) in zip(specs, batched_cct(system_for(case, *op), specs)):
            rows.append({"load_scale": op[0], "dispatch_scale": op[1], "substation_x_scale": op[2], "code": code,
                         "r": r, "a": a, "b": b, "mode": mode, "cct_s": cct, "verdict_above": above})
        if progress:
            progress(f"{case}: OOD point {i + 1}/{len(table_points(case))} {op} done, "
                     f"{time.perf_counter() - start:.0f} s")
    return rows


@lru_cache(maxsize=8)
def ood_cct_table(case: str):
    """The shipped OOD calibration table of ``case`` (a :class:`CctTable`, cached)."""
    _check_case(case)
    path = ood_table_path(case)
    if not os.path.exists(path):
        raise ValueError(f"case {case!r}: no OOD CCT table {path} (write it with python -m dgenv.scenario_sets "
                         f"--case {case} --cct-ood)")
    return read_cct_table(path, case)


def seed_for(case: str, sets_version: int) -> int:
    """The fixed seed of ``case``'s test-ood draw."""
    return zlib.crc32(f"dgenv-scenario-sets/{case}/{NAME}/v{sets_version}".encode())


def _plan(rng, size: int) -> list:
    """Shuffled ``(band, group)`` slots: exact band quotas, :data:`OOD_SHARE` of each at OOD points."""
    counts = _band_counts(size, DEFAULT_BAND_WEIGHTS)
    ood = _band_counts(int(round(size * OOD_SHARE)), counts)
    slots = [(band, GROUPS[0]) for band in BANDS for _ in range(ood.get(band, 0))]
    slots += [(band, GROUPS[1]) for band in BANDS for _ in range(counts.get(band, 0) - ood.get(band, 0))]
    return _shuffled(rng, slots)


def _spaces(case: str) -> dict:
    """The sampler of each group: the new locations, the OOD table, that group's points."""
    locs = ood_locations(case)
    common = dict(codes=CODES, locations=locs, known_locations=locs, table=ood_cct_table(case),
                  missing_share=MISSING_SHARE)
    return {GROUPS[0]: _Space(case, points=OOD_POINTS[case], **common),
            GROUPS[1]: _Space(case, points=IN_RANGE_POINTS[case], nominal_share=IN_RANGE_NOMINAL_SHARE, **common)}


def draw_test_ood(case: str, sets_version: int, size: int = SIZE) -> tuple:
    """The ``size`` scenarios of ``case``'s test-ood set, ids ``<case>/test-ood/<k:04d>`` (deterministic)."""
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"size: must be a positive integer, got {size!r}")
    rng = np.random.default_rng(seed_for(case, sets_version))
    spaces = _spaces(case)
    seen, out = set(), []
    for k, (band, group) in enumerate(_plan(rng, size)):
        for _ in range(MAX_REPEATS):
            scn = spaces[group].scenario(rng, f"{case}/{NAME}/{k:04d}", band, "cct-relative",
                                         extra_tags=(group, "ood-location"))
            if physical_key(scn) not in seen:
                break
        else:
            raise ValueError(f"size: {case} cannot supply {size} distinct test-ood scenarios "
                             f"(slot {k}, {band} at an {group}, repeated {MAX_REPEATS} times)")
        seen.add(physical_key(scn))
        out.append(scn)
    return tuple(out)


def target() -> dict:
    """The intended proportions, stored in the set file."""
    return {"size": SIZE, "severity": DEFAULT_BAND_WEIGHTS, "ood_point_share": OOD_SHARE,
            "nominal_share_of_in_range": IN_RANGE_NOMINAL_SHARE,
            "code_weights_drawn": {str(c): DEFAULT_CODE_WEIGHTS[c] for c in CODES},
            "modes": {"trip": 0.5, "keep": 0.5}, "fault_r_share_of_3phase": FAULT_R_SHARE,
            "fault_r_levels_pu": list(R_LEVELS), "missing_controllers": MISSING_SHARE}


def outside_grid(op, case: str) -> bool:
    """True when an operating point ``(load, dispatch, sub)`` leaves the calibrated grid's range in
    at least one coordinate (the range of the case's train set)."""
    grid = OPERATING_POINTS[case]
    return any(not min(p[i] for p in grid) - 1e-12 <= op[i] <= max(p[i] for p in grid) + 1e-12 for i in range(3))

