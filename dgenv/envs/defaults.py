"""The four environments, their cases and their default scenario lists.

Default scenarios (used when an environment is built without ``scenarios=``): the disturbances
the dissertation studies on each system (sections 4.3.3, 4.4.1, 4.4.2, 5.4.1), each in both
clearing modes (``trip``: the fault removed and the line opened, PST's behaviour; ``keep``: the
fault removed, the line kept), bolted three-phase faults at the ``a`` end of line ``a-b``, at the
nominal operating point. Episodes draw one of them uniformly (seeded by ``reset(seed=...)``). The calibrated
train/val/test sets of :mod:`dgenv.scenario_sets` are selected by name (``scenarios="train"``).

The data (each environment's names and title, the default faults, the bus-tie) live in the
case profiles, :data:`dgenv.cases.profiles.PROFILES`; the tables here are derived from them.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..cases.profiles import PROFILES
from ..scenarios import Scenario, fault


@dataclass(frozen=True)
class EnvInfo:
    """One environment: PettingZoo module name, Gymnasium id, case, title and task version."""

    name: str
    gym_id: str
    case: str
    title: str
    version: int = 0


ENVS = {case: EnvInfo(p.env_name(0), p.gym_id(0), case, p.title) for case, p in PROFILES.items()}
# the v1 tasks: the same cases, every DG agent also setting its power and voltage references
ENVS_V1 = {case: EnvInfo(p.env_name(1), p.gym_id(1), case, p.title, 1) for case, p in PROFILES.items()}
BY_NAME = {info.name: info for table in (ENVS, ENVS_V1) for info in table.values()}
BY_GYM_ID = {info.gym_id: info for table in (ENVS, ENVS_V1) for info in table.values()}

# the bus-tie the ``isolate`` action opens, per case (CaseProfile.bus_tie)
CASE_BUS_TIE = {case: p.bus_tie for case, p in PROFILES.items() if p.bus_tie is not None}


def info_for(name: str) -> EnvInfo:
    """The :class:`EnvInfo` of a case name (its v0 task), a PettingZoo module name or a Gymnasium id."""
    for table in (ENVS, BY_NAME, BY_GYM_ID):
        if name in table:
            return table[name]
    known = sorted(ENVS) + sorted(BY_NAME) + sorted(BY_GYM_ID)
    raise ValueError(f"environment {name!r}: unknown (known: {', '.join(known)})")


def default_scenarios(case: str) -> tuple:
    """The default scenario list of ``case`` (module docstring), a tuple of :class:`Scenario`."""
    if case not in PROFILES:
        raise ValueError(f"default scenarios: no environment for case {case!r} (cases: {sorted(PROFILES)})")
    out = []
    for (a, b), t_on, t_off in PROFILES[case].default_faults:
        for mode in ("trip", "keep"):
            key = f"{a}-{b}-{1000 * (t_off - t_on):.0f}ms-{mode}"
            out.append(Scenario(id=f"{case}/default/{key}", case=case,
                                disturbances=(fault(a, b, t_on, t_off, mode=mode),), tags=("default",)))
    return tuple(out)
