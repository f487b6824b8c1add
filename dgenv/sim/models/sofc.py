"""SOFC: solid oxide fuel cell stack with its power conditioning unit (PCU, inverter).

Sources: J. Padulles, G. W. Ault, J. R. McDonald, "An integrated SOFC plant dynamic model for
power systems simulation", J. Power Sources 86 (2000) 495-500 (stack); Y. Zhu, K. Tomsovic,
"Development of models for analyzing the load-following performance of microturbines and
fuel cells", Electric Power Systems Research 62 (2002) 1-11 (100 kW parameters, utilisation
limits, PCU); dissertation sections 3.3.3-3.3.4 and 4.3.2 (PI power control through the
inverter angle, PI voltage control through the modulation index). Parameter values (defaults
below) as tabulated by Zhu-Tomsovic and repeated in later reviews (e.g. the SOFC-control review
in Protection and Control of Modern Power Systems, 2022, Table 1).

Stack (SI units; kmol, atm, A, V)::

    Kr = N0 / (4 F),   Iref = Pref / Vfc              current demanded by the set point
    Tf   qH2'  = 2 Kr Iref / Uopt - qH2               fuel processor (follows the demand)
    tH2  pH2'  = (qH2 - 2 Kr I) / KH2 - pH2
    tO2  pO2'  = (qH2 / rHO - Kr I) / KO2 - pO2
    tH2O pH2O' = 2 Kr I / KH2O - pH2O
    Vfc = N0 (E0 + R T / (2 F) ln(pH2 sqrt(pO2) / pH2O)) - r I
    Te   I'    = clip(Iref, Umin qH2 / (2 Kr), Umax qH2 / (2 Kr)) - I

PCU (per unit on the system base): the inverter is a voltage source ``Eac = m kv Vfc`` at angle
``delta`` behind the coupling reactance ``X`` (a Norton source for the network, like a
machine). Filtered measurements ``Tm Pm' = P - Pm``, ``Tm Vm' = |V| - Vm`` feed the PIs::

    Pdc = Vfc I                                                        stack power
    delta = xi_p + kp_p (Pdc - Pm),    xi_p' = ki_p (Pdc - Pm)         power control
    m = clip(xi_v + kp_v (Vref - Vm), mmin, mmax),  xi_v' = ki_v (Vref - Vm)   voltage control

The stack current follows the power set point (within the utilisation limits, so a fast
increase waits for the fuel processor), and the inverter's power control passes the stack's DC
power to the AC side: the DC link is not modelled, but no power is created in it either (a
reading of Zhu-Tomsovic's PCU in which the AC power cannot outrun the stack). ``kv`` is set
at initialisation so that the steady modulation index is ``m0``.
Disconnection during a fault: ``GenSwitch`` (the PCU integrators hold while it is off);
resynchronised reconnection: ``Simulator.resynchronise`` puts the inverter angle back at the
bus angle plus its pre-disconnection offset before the breaker closes.

Machine slot: the machine family's common columns (``layout.M_M``, ``M_XD2`` = ``X``, ``M_FN``,
``M_YNR``, ``M_YNI``, ``M_KIND``), then the fuel cell's own, named ``C_<field>`` here; its states
are ``layout.X_DELTA`` (the power-PI integral ``xi_p``, the inverter angle in rad),
``layout.X_OMEGA`` (held at 1) and its own, named ``X_<state>`` here.
"""

import math

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Link, MachineInit, ModelSpec, Param, PowerReference

F_KMOL = 96485e3        # C/kmol
R_KMOL = 8314.0         # J/(kmol K)

# The SOFC's own columns of the machine row, after the family's common ones (columns 25-52; 22-24
# are Motor3's): the stack, the PCU, then the ones set at initialisation (C_KR = N0/(4F),
# C_KV = the inverter's voltage factor, the references, C_PBASE = the system base in W)
(C_N0, C_T, C_E0, C_R, C_KR, C_KH2, C_KH2O, C_KO2, C_TH2, C_TH2O, C_TO2, C_RHO, C_TE, C_TF, C_UMAX, C_UMIN,
 C_UOPT, C_KPP, C_KIP, C_KPV, C_KIV, C_TM, C_MMIN, C_MMAX, C_KV, C_PREF, C_VREF, C_PBASE) = range(25, 53)
# The SOFC's own states of its machine slot, after X_DELTA and X_OMEGA: the modulation-PI integral,
# the filtered P and V, the stack current (A), the hydrogen inflow (kmol/s), and the partial
# pressures of H2, O2 and H2O (atm)
X_XIV, X_PM, X_VM, X_I, X_QH2, X_PH2, X_PO2, X_PH2O = range(L.X_OMEGA + 1, L.X_OMEGA + 9)

SPEC = ModelSpec(
    name="SOFC",
    group="fuel_cell",
    doc="Solid oxide fuel cell with power conditioning unit.",
    params=(
        Param("Sn", 0.1, "MVA", "rating", positive=True),
        Param("Vn", None, "kV", "rated AC voltage", positive=True),
        Param("N0", 384, "-", "cells in series", positive=True),
        Param("T", 1273.0, "K", "stack temperature", positive=True),
        Param("E0", 1.18, "V", "ideal standard potential", positive=True),
        Param("r", 0.126, "ohm", "ohmic loss", low=0.0),
        Param("KH2", 8.43e-4, "kmol/(s atm)", "valve molar constant, hydrogen", positive=True),
        Param("KH2O", 2.81e-4, "kmol/(s atm)", "valve molar constant, water", positive=True),
        Param("KO2", 2.52e-3, "kmol/(s atm)", "valve molar constant, oxygen", positive=True),
        Param("tH2", 26.1, "s", "hydrogen response time", positive=True),
        Param("tH2O", 78.3, "s", "water response time", positive=True),
        Param("tO2", 2.91, "s", "oxygen response time", positive=True),
        Param("rHO", 1.145, "-", "hydrogen to oxygen flow ratio", positive=True),
        Param("Te", 0.8, "s", "electrical response time", positive=True),
        Param("Tf", 5.0, "s", "fuel processor response time", positive=True),
        Param("Umax", 0.9, "-", "maximum fuel utilisation", positive=True, high=1.0),
        Param("Umin", 0.8, "-", "minimum fuel utilisation", positive=True, high=1.0),
        Param("Uopt", 0.85, "-", "optimal fuel utilisation", positive=True, high=1.0),
        Param("X", 0.1, "pu", "coupling reactance on Sn", positive=True),
        Param("kp_p", 0.1, "rad/pu", "power PI, proportional gain"),
        Param("ki_p", 2.0, "rad/(pu s)", "power PI, integral gain"),
        Param("kp_v", 0.1, "1/pu", "voltage PI, proportional gain"),
        Param("ki_v", 2.0, "1/(pu s)", "voltage PI, integral gain"),
        Param("Tm", 0.02, "s", "measurement filter time constant", positive=True),
        Param("m0", 0.8, "-", "steady modulation index (sets kv)", positive=True),
        Param("mmin", 0.2, "-", "minimum modulation index", positive=True),
        Param("mmax", 1.2, "-", "maximum modulation index", positive=True),
    ),
    links=(Link("bus", ("Bus",), "terminal bus"), Link("gen", ("PV",), "static generator it replaces")),
    extra_check=lambda r: (
        "utilisation limits must satisfy Umin <= Uopt <= Umax" if not r["Umin"] <= r["Uopt"] <= r["Umax"]
        else ("mmin < m0 < mmax is required" if not r["mmin"] < r["m0"] < r["mmax"] else None)),
    family="mach",
    typed=True,
    columns={"kp_p": C_KPP, "ki_p": C_KIP, "kp_v": C_KPV, "ki_v": C_KIV, "pref": C_PREF,
             "vref": C_VREF},
    states={L.X_DELTA: "xi_p", X_XIV: "xi_v", X_PM: "pm", X_VM: "vm", X_I: "i_fc",
            X_QH2: "q_h2", X_PH2: "p_h2", X_PO2: "p_o2", X_PH2O: "p_h2o"},
    # the real-power command; no lower limit of its own; the electrical and fuel-processor lags
    power_reference=PowerReference(C_PREF, lags=lambda m: float(m[C_TE] + m[C_TF])),
)


def _stack_voltage(n0, t, e0, r, ph2, po2, ph2o, i):
    return n0 * (e0 + R_KMOL * t / (2 * F_KMOL) * math.log(ph2 * math.sqrt(po2) / ph2o)) - r * i


def machine_row(rec: dict, sb: float) -> np.ndarray:
    """Machine-slot row of a fuel cell (references and ``kv`` are set by ``init_states``)."""
    zb = sb / rec["Sn"]
    row = np.zeros(L.N_MACH)
    row[L.M_KIND] = SPEC.code
    row[L.M_M] = 1.0
    row[L.M_XD2] = rec["X"] * zb
    y = 1.0 / complex(0.0, row[L.M_XD2])
    row[L.M_YNR], row[L.M_YNI] = y.real, y.imag
    row[L.M_FN] = 60.0
    for col, key in ((C_N0, "N0"), (C_T, "T"), (C_E0, "E0"), (C_R, "r"),
                     (C_KH2, "KH2"), (C_KH2O, "KH2O"), (C_KO2, "KO2"), (C_TH2, "tH2"),
                     (C_TH2O, "tH2O"), (C_TO2, "tO2"), (C_RHO, "rHO"), (C_TE, "Te"),
                     (C_TF, "Tf"), (C_UMAX, "Umax"), (C_UMIN, "Umin"), (C_UOPT, "Uopt"),
                     (C_KPP, "kp_p"), (C_KIP, "ki_p"), (C_KPV, "kp_v"), (C_KIV, "ki_v"),
                     (C_TM, "Tm"), (C_MMIN, "mmin"), (C_MMAX, "mmax")):
        row[col] = rec[key]
    row[C_KR] = rec["N0"] / (4 * F_KMOL)
    row[C_PBASE] = sb * 1e6
    return row


def steady_stack(row: np.ndarray, p_watt: float, name: str):
    """Stack current and states delivering ``p_watt``: ``(I, qH2, pH2, pO2, pH2O, Vfc)``."""
    kr, uopt = row[C_KR], row[C_UOPT]

    def state(i):
        q = 2 * kr * i / uopt
        ph2 = (q - 2 * kr * i) / row[C_KH2]
        po2 = (q / row[C_RHO] - kr * i) / row[C_KO2]
        ph2o = 2 * kr * i / row[C_KH2O]
        v = _stack_voltage(row[C_N0], row[C_T], row[C_E0], row[C_R], ph2, po2, ph2o, i)
        return q, ph2, po2, ph2o, v

    if p_watt <= 0:
        raise ValueError(f"SOFC {name}: its dispatch must be positive, got {p_watt:.1f} W")
    grid = np.linspace(1.0, 5000.0, 5000)
    pw = np.array([state(i)[4] * i for i in grid])
    k = int(np.argmax(pw >= p_watt)) if np.any(pw >= p_watt) else -1
    if k <= 0:
        raise ValueError(f"SOFC {name}: the stack cannot deliver {p_watt / 1e3:.1f} kW (maximum "
                         f"{pw.max() / 1e3:.1f} kW)")
    lo, hi = grid[k - 1], grid[k]
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if state(mid)[4] * mid < p_watt else (lo, mid)
    i = 0.5 * (lo + hi)
    return (i,) + state(i)


def init_states(row: np.ndarray, rec: dict, v: complex, s: complex):
    """States ``x[18]`` of a fuel cell injecting ``s`` (system base) at bus voltage ``v``."""
    name = rec["idx"]
    i_dc, q, ph2, po2, ph2o, vfc = steady_stack(row, s.real * row[C_PBASE], name)
    i_ac = np.conj(s / v)
    e = v + 1j * row[L.M_XD2] * i_ac
    row[C_KV] = abs(e) / (rec["m0"] * vfc)
    row[C_PREF] = s.real
    row[C_VREF] = abs(v)
    x = np.zeros(L.NSTATE)
    x[L.X_DELTA] = np.angle(e)
    x[L.X_OMEGA] = 1.0
    x[X_XIV] = rec["m0"]
    x[X_PM] = s.real
    x[X_VM] = abs(v)
    x[X_I], x[X_QH2], x[X_PH2], x[X_PO2], x[X_PH2O] = i_dc, q, ph2, po2, ph2o
    return x


@jit(inline="always")
def _vfc(x, g, mp):
    i = x[g, X_I]
    return mp[g, C_N0] * (mp[g, C_E0] + R_KMOL * mp[g, C_T] / (2.0 * F_KMOL) * math.log(
        x[g, X_PH2] * math.sqrt(x[g, X_PO2]) / x[g, X_PH2O])) - mp[g, C_R] * i


@jit(inline="always")
def internal_emf(x, g, mp):
    """Inverter voltage in the network frame and the frame rotation (as machines return)."""
    pdc = _vfc(x, g, mp) * x[g, X_I] / mp[g, C_PBASE]
    delta = x[g, L.X_DELTA] + mp[g, C_KPP] * (pdc - x[g, X_PM])
    m = x[g, X_XIV] + mp[g, C_KPV] * (mp[g, C_VREF] - x[g, X_VM])
    m = min(max(m, mp[g, C_MMIN]), mp[g, C_MMAX])
    e = m * mp[g, C_KV] * _vfc(x, g, mp)
    ang = delta - 0.5 * math.pi
    return complex(e * math.cos(delta), e * math.sin(delta)), complex(math.cos(ang), -math.sin(ang))


@jit(inline="always")
def derivatives(x, dx, g, mp, id_, iq, te, p, vt, online, vf, tm):
    """Fuel-cell and PCU state derivatives; ``p`` (system base) and ``vt`` at the terminal
    (``id_``, ``iq``, ``te``, ``vf``, ``tm`` unused: the machine signature of
    ``dgenv.sim.dispatch``).

    While the unit is disconnected (``online`` false) the PCU's integrators and measurement
    filters hold their values (no windup); the stack keeps following its set point.
    """
    kr = mp[g, C_KR]
    i = x[g, X_I]
    q = x[g, X_QH2]
    vfc = _vfc(x, g, mp)
    demand = mp[g, C_PREF] * mp[g, C_PBASE] / vfc if vfc > 1.0 else 0.0
    iref = min(max(demand, mp[g, C_UMIN] * q / (2.0 * kr)), mp[g, C_UMAX] * q / (2.0 * kr))
    if online:
        dx[g, L.X_DELTA] = mp[g, C_KIP] * (vfc * i / mp[g, C_PBASE] - x[g, X_PM])
        dx[g, X_XIV] = mp[g, C_KIV] * (mp[g, C_VREF] - x[g, X_VM])
        dx[g, X_PM] = (p - x[g, X_PM]) / mp[g, C_TM]
        dx[g, X_VM] = (vt - x[g, X_VM]) / mp[g, C_TM]
    else:
        dx[g, L.X_DELTA] = 0.0
        dx[g, X_XIV] = 0.0
        dx[g, X_PM] = 0.0
        dx[g, X_VM] = 0.0
    dx[g, L.X_OMEGA] = 0.0
    dx[g, X_I] = (iref - i) / mp[g, C_TE]
    dx[g, X_QH2] = (2.0 * kr * demand / mp[g, C_UOPT] - q) / mp[g, C_TF]
    dx[g, X_PH2] = ((q - 2.0 * kr * i) / mp[g, C_KH2] - x[g, X_PH2]) / mp[g, C_TH2]
    dx[g, X_PO2] = ((q / mp[g, C_RHO] - kr * i) / mp[g, C_KO2] - x[g, X_PO2]) / mp[g, C_TO2]
    dx[g, X_PH2O] = (2.0 * kr * i / mp[g, C_KH2O] - x[g, X_PH2O]) / mp[g, C_TH2O]


PHYSICAL_STATES = (X_I, X_QH2, X_PH2, X_PO2, X_PH2O)
"""The stack's states (A, kmol/s, atm): the linearisation scales their perturbation by their size."""


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: the stack's always, the PCU's while connected
    (``dgenv.smallsignal``): state index within the block -> boolean mask (B, ng) from the batched
    family rows ``row``, machine rows ``mp`` and connection flags ``gon``."""
    on = np.ones(mp.shape[:2], dtype=bool)
    out = {k: on for k in PHYSICAL_STATES}
    out.update({k: gon > 0 for k in (L.X_DELTA, X_XIV, X_PM, X_VM)})
    return out


def init_slot(rec: dict, system) -> MachineInit:
    """The fuel cell's slot at the power flow of ``system`` (``dgenv.sim.system``)."""
    row = machine_row(rec, system.mva)
    s = system.pf.gen_s[rec["gen"]]
    x = init_states(row, rec, system.pf.v[system.net.bus_index[rec["bus"]]], s)
    return MachineInit(row, x, s.real, (row[L.M_XD2], row[L.M_XD2], False))


def reconcile(system, g: int, vt: float, pe: float) -> None:
    """Re-reference slot ``g`` to the dynamic network solution at t = 0 (terminal voltage ``vt``,
    power ``pe``): the power and voltage references, their measurements and the stack."""
    system.mach[g, C_PREF] = pe
    system.mach[g, C_VREF] = vt
    system.x0[g, X_PM] = pe
    system.x0[g, X_VM] = vt
    stack = steady_stack(system.mach[g], pe * system.mach[g, C_PBASE], system.gen_ids[g])
    system.x0[g, list(PHYSICAL_STATES)] = stack[:5]
