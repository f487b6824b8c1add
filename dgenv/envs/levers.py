"""The v1 levers of a DG agent: its prime mover's power reference and its exciter's voltage reference.

Each v1 agent acts, besides its stabiliser setting and breaker, on two references of its own DG
(``docs/environments.md``, "v1"). :func:`lever_specs` reads, for every agent, which parameter
column carries each reference and its limits from the case's data:

**Power reference (fuel runback)**, in the reference's own unit (pu of the turbine rating, or
system-base pu for the fuel cell):

=========  ====================================  =====================================  ======================
prime      reference (column)                    floor                                  source
=========  ====================================  =====================================  ======================
LFPI       ``LFPI.pref``: the load-following     the power the ROWEN gives at the PI's  dissertation Fig. 4.1,
(MT)       PI's power reference, pu of ``Tn``    output floor ``Fd = umin``: ``af2 +    section 4.2.2; Rowen
                                                 bf2 a (K6 + K3 umin)/(c + a KF)``      1983 (``lfpi.py``,
                                                 (0.001 pu with Table C.1's values:     ``rowen.py``)
                                                 no load)
RGOV       ``RGOV.Fd0``: the speed governor's    ``max(fmin, 0)``: ``Fd = 0`` leaves    Rowen 1983 Fig. 1;
(ship GT)  load reference, pu fuel demand        ROWEN's no-load fuel ``K6``            ``rgov.py``
GAST       ``GAST.pref = R tm0``                 ``R VMIN`` (valve at its minimum)      PSS/E GAST; ``gast.py``
SOFC       ``SOFC.pref``: the stack's power      ``SOFC_FLOOR`` x rating (ours: the     Zhu-Tomsovic 2002;
           command, system-base pu               model gives no minimum output)         ``sofc.py``
=========  ====================================  =====================================  ======================

The ceiling is the pre-fault reference (the dispatch; for LFPI also ``umax``, which the dispatch
never exceeds). The LFPI's load following is slow (``kp = 0.0096``, ``ki = 0.22`` 1/s on
``ieee37_3mt``: the electrical power answers a reference step with a time constant of about 4 s),
so a runback below the pre-fault reference also lowers the PI's output ceiling ``LFPI.umax`` to
the fuel demand that holds the new reference in steady state (ROWEN at rated speed:
``Fd = ((p - af2) (c/a + KF)/bf2 - K6)/K3``, kept above ``umin + FD_MARGIN``): the fuel then
falls at once, through the ROWEN's fuel-path lags only, as a turbine runback does; back at the
pre-fault reference ``umax`` returns to the case's value. The reference moves towards its target
by at most ``rate * T`` per control interval ``T``. Neither PSS/E's GAST/GAST2A nor the
dissertation give a reference ramp for these units, so the rate is the fastest ramp their power
path can follow: the inverse of the sum of its lags, per unit of the reference's range per second
(ROWEN: ``1/(b + TF + ECR + TCD)`` = 1/0.66 s with Table C.1's values; GAST: ``1/(T1 + T2)``;
SOFC: ``1/(Te + Tf)`` = 1/5.8 s, the stack's electrical and fuel-processor response times).
Discrete levels (:data:`FUEL_LEVELS`): hold, then the pre-fault reference and runbacks to 75, 50,
25 % of it, then the floor.

**Voltage reference (field forcing)**: ``SEXS.vref`` / ``EXST1.vref`` (the exciter's reference,
``vi = vref - vt + vs``), or the fuel cell's ``SOFC.vref`` (its modulation-index PI's terminal
voltage reference), raised by an offset in ``[0, VREF_MAX]`` pu over the case's value. The
exciter's own limits still bound the field (SEXS ``EMAX``, EXST1 ``VRMAX``; the inverter's
``mmax``): with the feeders' SEXS (K = 50) a +0.15 pu step asks for 7.5 pu more field than
the 3.1 pu in force, beyond ``EMAX = 6``, so the top offset is full field forcing; on the ship
(K = 20) +0.15 pu asks for 3 pu more, also beyond its ``EMAX = 5``. Discrete levels
(:data:`VREF_OFFSETS`): hold, then +0, +0.05, +0.10, +0.15 pu.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim import layout as L, models

FUEL_LEVELS = (1.0, 0.75, 0.5, 0.25, 0.0)   # discrete fuel targets: fraction of the pre-fault reference; 0: floor
VREF_OFFSETS = (0.0, 0.05, 0.10, 0.15)        # discrete exciter reference offsets, pu
VREF_MAX = 0.15                              # pu: the largest voltage reference offset
SOFC_FLOOR = 0.1                             # the fuel cell's lowest power command, pu of its rating
FD_MARGIN = 1e-3                             # pu: the LFPI's runback ceiling stays this far above umin
N_FUEL = 1 + len(FUEL_LEVELS)                # discrete fuel choices: hold + the levels
N_VREF = 1 + len(VREF_OFFSETS)               # discrete voltage-reference choices: hold + the offsets


@dataclass(frozen=True)
class LeverSpec:
    """Where one agent's references live and their limits (module docstring).

    ``fuel_model``: ``"LFPI"``, ``"RGOV"``, ``"GAST"`` or ``"SOFC"``; ``fuel_family`` /
    ``fuel_col``: the parameter array (``"gov"`` or ``"mach"``) and column of the power
    reference; ``fuel_floor``: its lowest value (the reference's unit); ``fuel_rate``: the
    largest change per second, as a fraction of ``ref0 - floor`` per second. ``vref_family`` /
    ``vref_col``: the voltage reference's array (``"exc"`` or ``"mach"``) and column.
    """

    fuel_model: str
    fuel_family: str
    fuel_col: int
    fuel_floor: float
    fuel_rate: float
    vref_model: str
    vref_family: str
    vref_col: int

    @property
    def has_cap(self) -> bool:
        """Whether a runback also lowers the model's fuel-demand ceiling (``PowerReference.ceiling``)."""
        return models.spec(self.fuel_model).power_reference.ceiling is not None


def _fuel_lever(system, g):
    """``(model, family, column, floor, rate)`` of the power reference of machine slot ``g``: the
    reference of the model in the slot that declares one in use (``ModelSpec.power_reference``);
    its floor, or :data:`SOFC_FLOOR` of the unit's rating where the model has no limit of its own;
    its rate, the inverse of its power path's lags."""
    arrays = {"mach": system.mach, "exc": system.exc, "pss": system.pss, "gov": system.gov}
    for (name, idx), slot in system.slot_of.items():
        ref = models.spec(name).power_reference if slot == g else None
        if ref is None:
            continue
        family = models.spec(name).family
        row = arrays[family][g]
        if ref.active is not None and not ref.active(row):
            continue
        if ref.floor is not None:
            floor = ref.floor(row)
        else:
            floor = SOFC_FLOOR * system.case.find(name, idx)["Sn"] / system.case.mva
        return name, family, ref.column, floor, 1.0 / ref.lags(row)
    holders = sorted(s.name for s in models.REGISTRY.values() if s.power_reference is not None)
    raise ValueError(f"machine {system.gen_ids[g]}: no model with a power reference in use ({', '.join(holders)}), "
                     "so no fuel lever")


def _vref_lever(system, g):
    """``(model, family, column)`` of the voltage reference of machine slot ``g``: the machine
    model's own (a fuel cell's inverter) or its exciter's."""
    machine = models.of_code("mach", int(system.mach[g, L.M_KIND]))
    if "vref" in models.spec(machine).columns:
        return machine, "mach", models.spec(machine).columns["vref"]
    etype = int(system.exc[g, L.E_TYPE])
    if etype:
        name = models.of_code("exc", etype)
        return name, "exc", models.spec(name).columns["vref"]
    raise ValueError(f"machine {system.gen_ids[g]}: no exciter ({' or '.join(models.by_group('exciter'))}), "
                     "so no voltage-reference lever")


def lever_specs(system, machine_slots) -> list:
    """One :class:`LeverSpec` per agent (machine slots in agent order) of ``system``."""
    out = []
    for g in machine_slots:
        g = int(g)
        fm, ff, fc, floor, rate = _fuel_lever(system, g)
        vm, vf, vc = _vref_lever(system, g)
        out.append(LeverSpec(fm, ff, fc, float(floor), float(rate), vm, vf, vc))
    return out


def reference_rows(system, specs, machine_slots) -> tuple:
    """``(ref0, floor, vref0)``, one value per agent: the pre-fault power reference, its floor
    (at most ``ref0``) and the case's voltage reference, read from the initialised ``system``."""
    arrays = {"gov": system.gov, "exc": system.exc, "mach": system.mach}
    ref0 = np.array([arrays[s.fuel_family][g, s.fuel_col] for s, g in zip(specs, machine_slots)], dtype=float)
    floor = np.minimum(np.array([s.fuel_floor for s in specs]), ref0)
    vref0 = np.array([arrays[s.vref_family][g, s.vref_col] for s, g in zip(specs, machine_slots)], dtype=float)
    return ref0, floor, vref0


def fuel_cap_rows(system, specs, machine_slots) -> tuple:
    """``(slope, intercept, umin, umax)`` per agent: the steady fuel demand for a power reference
    ``p`` is ``slope * p + intercept`` (the model's ``PowerReference.ceiling``: the LFPI on
    ROWEN at rated speed); zeros where the agent's model has no fuel-demand ceiling."""
    arrays = {"mach": system.mach, "exc": system.exc, "pss": system.pss, "gov": system.gov}
    out = np.zeros((4, len(specs)))
    for a, (s, g) in enumerate(zip(specs, machine_slots)):
        if s.has_cap:
            out[:, a] = models.spec(s.fuel_model).power_reference.ceiling(arrays[s.fuel_family][int(g)])
    return tuple(out)
