"""GENROU: round-rotor synchronous machine with subtransient fluxes (PSS/E GENROU, ANDES GENROU).

Source: PSS/E Model Library, GENROU; equations as implemented in ANDES 2.0
(``andes/models/synchronous/genrou.py``, ``genbase.py``, stator flux model ``Flux0``: stator
transients neglected and the speed effect on the stator voltage ignored, so the machine
presents a constant subtransient impedance ``ra + j*xd2`` to the network). PSS/E's GENROU has a
single subtransient reactance: ``xq2`` must equal ``xd2``. Saturation is not modelled.

States (per unit on the machine base; rad; pu speed)::

    delta' = 2*pi*fn * (omega - 1)
    M * omega' = tm - te - D * (omega - 1)
    Td10 * e1q' = vf - XadIfd
    Tq10 * e1d' = -XaqI1q
    Td20 * e2d' = -e2d + e1q - (xd1 - xl) * Id
    Tq20 * e2q' = -e2q + e1d + (xq1 - xl) * Iq

with ``gd1 = (xd2-xl)/(xd1-xl)``, ``gq1 = (xq2-xl)/(xq1-xl)``, ``gd2 = (xd1-xd2)/(xd1-xl)^2``,
``gq2 = (xq1-xq2)/(xq1-xl)^2`` and the algebraic relations::

    psi2d = gd1*e1q + (1 - gd1)*e2d          psi2q = gq1*e1d + (1 - gq1)*e2q
    XadIfd = e1q + (xd - xd1)*(gd1*Id - gd2*e2d + gd2*e1q)
    XaqI1q = e1d + (xq - xq1)*(gq2*e1d - gq2*e2q - gq1*Iq)
    vd + j*vq = (psi2q + j*psi2d) - (ra + j*xd2) * (Id + j*Iq)
    te = psid*Iq - psiq*Id = (vq + ra*Iq)*Iq + (vd + ra*Id)*Id

The d-q frame relates to the network (real, imaginary) frame by
``V_net = (vd + j*vq) * exp(j*(delta - pi/2))`` (ANDES: ``vd = V sin(delta - a)``,
``vq = V cos(delta - a)``). The network sees a Norton source ``E''/(ra + j*xd2)`` in parallel
with ``1/(ra + j*xd2)``, which keeps the network equations linear.

Units: ``Sn`` MVA, ``Vn`` kV, reactances pu on (Sn, Vn), ``M = 2H`` s, time constants s. The
simulator converts impedances (``x * Sb/Sn``) and inertia/damping (``M * Sn/Sb``) to the
system base exactly as ANDES does; flux states are base independent.

Machine slot: the machine family's common columns (``layout.M_*``, which GENCLS fills too), and
GENROU's own, named ``C_<name>`` here: the leakage reactance ``xl`` and the subtransient
coefficients ``gd2``, ``gq2``, which only its round-rotor equations read (where
``layout.M_ISROU`` is 1).
"""

import cmath
import math

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Andes, Link, MachineInit, ModelSpec, Param

# GENROU's own columns of the machine row, among the family's common ones (columns 3, 16, 17)
C_XL, C_GD2, C_GQ2 = 3, 16, 17


def _check(r):
    if abs(r["xq2"] - r["xd2"]) > 1e-12:
        return f"xq2 ({r['xq2']}) must equal xd2 ({r['xd2']}): GENROU has one subtransient reactance"
    if not r["xl"] < r["xd2"] < r["xd1"] <= r["xd"]:
        return "reactances must satisfy xl < xd2 < xd1 <= xd"
    if not r["xd2"] < r["xq1"] <= r["xq"]:
        return "reactances must satisfy xq2 < xq1 <= xq"
    if r.get("S10", 0.0) != 0.0 or r.get("S12", 0.0) not in (0.0, 1.0):
        return "saturation (S10, S12) is not modelled: set S10 = 0"
    return None


# Parameters and links every synchronous machine model has (GENCLS reuses them).
MACHINE_PARAMS = (
    Param("Sn", None, "MVA", "machine rating", positive=True),
    Param("Vn", None, "kV", "rated voltage", positive=True),
    Param("fn", 60.0, "Hz", "rated frequency", positive=True),
    Param("M", None, "s", "inertia 2H", positive=True),
    Param("D", 0.0, "pu", "damping", low=0.0),
    Param("ra", 0.0, "pu", "armature resistance", low=0.0),
    # sequence data for unbalanced faults (dgenv/sim/sequence.py)
    Param("x2", -1.0, "pu", "negative-sequence reactance (-1: the subtransient / transient reactance)"),
    Param("x0", -1.0, "pu", "zero-sequence reactance (-1: half the negative-sequence reactance)"),
    Param("grounded", 0, "-", "1 if the neutral is solidly grounded (zero-sequence path)", low=0, high=1),
)
MACHINE_LINKS = (
    Link("bus", ("Bus",), "terminal bus"),
    Link("gen", ("PV", "Slack"), "static generator it replaces"),
)
# Parameters of ANDES 2.0.0's GENCLS (its GENROU adds the rest of the round-rotor data), in
# ANDES order, and the reference of a machine: ``gen`` names a device of ANDES group StaticGen.
ANDES_MACHINE_FIELDS = ('idx', 'u', 'name', 'bus', 'gen', 'coi', 'coi2', 'Sn', 'Vn', 'fn', 'D', 'M',
                        'ra', 'xl', 'xd1', 'kp', 'kw', 'S10', 'S12', 'gammap', 'gammaq')
ANDES_MACHINE_REFS = {"gen": "StaticGen"}


def andes_machine(rec: dict, r: dict, ctx) -> None:
    """ANDES GENROU / GENCLS of ``rec``: ``S10 = 0`` (no saturation, ours) is written
    ``S10 = 0, S12 = 1``, ANDES's no-saturation form; ``Vn`` (kV) defaults to the bus ``Vn`` and
    ``fn`` (Hz) to the system frequency. The machine quantities are on ``Sn``, ``Vn`` and ANDES
    converts them as dgenv does."""
    if float(r.get("S10", 0.0)) == 0.0:
        r["S10"], r["S12"] = 0.0, 1.0
    else:
        ctx.warnings.append(f"{ctx.where}: saturation S10={r['S10']}, S12={r.get('S12')} "
                            "is modelled by ANDES (not by dgenv v1)")
    r.setdefault("Vn", ctx.bus_vn.get(r["bus"], 110.0))
    r.setdefault("fn", ctx.freq)
    if r["Vn"] != ctx.bus_vn.get(r["bus"], r["Vn"]):
        ctx.warnings.append(f"{ctx.where}: Vn={r['Vn']} differs from the bus Vn")


def _step_constants(row) -> list:
    """``(label, T)`` of the constants (s) that bound the step: the open-circuit subtransient
    ones and the short-circuit transient and subtransient ones (a terminal fault makes them
    that fast); ``Tq'`` only where ``xq' < xq``."""
    out = [("Td0''", row[L.M_TD20]), ("Tq0''", row[L.M_TQ20]),
           ("Td' (short-circuit)", row[L.M_TD10] * row[L.M_XD1] / row[L.M_XD]),
           ("Td'' (short-circuit)", row[L.M_TD20] * row[L.M_XD2] / row[L.M_XD1]),
           ("Tq'' (short-circuit)", row[L.M_TQ20] * row[L.M_XD2] / row[L.M_XQ1])]
    if row[L.M_XQ1] < row[L.M_XQ]:
        out.append(("Tq' (short-circuit)", row[L.M_TQ10] * row[L.M_XQ1] / row[L.M_XQ]))
    return out


X2_DEFAULT = "xd2"
"""The reactance a negative-sequence reactance ``x2 < 0`` (not given) defaults to."""

SPEC = ModelSpec(
    name="GENROU",
    group="synchronous",
    doc="Round-rotor machine, subtransient model (PSS/E GENROU).",
    params=MACHINE_PARAMS + (
        Param("xl", None, "pu", "leakage reactance", low=0.0),
        Param("xd", None, "pu", "d-axis synchronous reactance", positive=True),
        Param("xq", None, "pu", "q-axis synchronous reactance", positive=True),
        Param("xd1", None, "pu", "d-axis transient reactance", positive=True),
        Param("xq1", None, "pu", "q-axis transient reactance", positive=True),
        Param("xd2", None, "pu", "subtransient reactance", positive=True),
        Param("xq2", None, "pu", "q-axis subtransient reactance (= xd2)", positive=True),
        Param("Td10", None, "s", "d-axis transient open-circuit time constant", positive=True),
        Param("Tq10", None, "s", "q-axis transient open-circuit time constant", positive=True),
        Param("Td20", None, "s", "d-axis subtransient open-circuit time constant", positive=True),
        Param("Tq20", None, "s", "q-axis subtransient open-circuit time constant", positive=True),
        Param("S10", 0.0, "pu", "saturation at 1.0 pu (must be 0)"),
        Param("S12", 0.0, "pu", "saturation at 1.2 pu (ignored)"),
    ),
    links=MACHINE_LINKS,
    extra_check=_check,
    family="mach",
    typed=True,
    states={L.X_DELTA: "delta", L.X_OMEGA: "omega", L.X_E1Q: "e1q", L.X_E1D: "e1d", L.X_E2D: "e2d", L.X_E2Q: "e2q"},
    time_constants=_step_constants,
    andes=Andes("GENROU", ANDES_MACHINE_FIELDS + ('xd', 'xq', 'xd2', 'xq1', 'xq2', 'Td10', 'Td20',
                                                  'Tq10', 'Tq20'),
                group="SynGen", refs=ANDES_MACHINE_REFS, adjust=andes_machine),
)


def machine_row(rec: dict, sb: float) -> np.ndarray:
    """Parameter row (``layout.M_*`` and ``C_*`` columns) on the system base ``sb`` (MVA)."""
    zb = sb / rec["Sn"]
    row = np.zeros(L.N_MACH)
    row[L.M_M] = rec["M"] / zb
    row[L.M_D] = rec["D"] / zb
    for col, key in ((L.M_RA, "ra"), (C_XL, "xl"), (L.M_XD, "xd"), (L.M_XQ, "xq"),
                     (L.M_XD1, "xd1"), (L.M_XQ1, "xq1"), (L.M_XD2, "xd2")):
        row[col] = rec[key] * zb
    row[L.M_TD10], row[L.M_TQ10] = rec["Td10"], rec["Tq10"]
    row[L.M_TD20], row[L.M_TQ20] = rec["Td20"], rec["Tq20"]
    row[L.M_FN] = rec["fn"]
    xl, xd1, xq1, x2 = row[C_XL], row[L.M_XD1], row[L.M_XQ1], row[L.M_XD2]
    row[L.M_GD1] = (x2 - xl) / (xd1 - xl)
    row[L.M_GQ1] = (x2 - xl) / (xq1 - xl)
    row[C_GD2] = (xd1 - x2) / (xd1 - xl) ** 2
    row[C_GQ2] = (xq1 - x2) / (xq1 - xl) ** 2
    row[L.M_ISROU] = 1.0
    row[L.M_KIND] = SPEC.code
    set_norton(row)
    return row


def set_norton(row: np.ndarray) -> None:
    """Store the Norton admittance ``1/(ra + j*xd2)`` derived from the row's ``ra``, ``xd2``."""
    y = 1.0 / complex(row[L.M_RA], row[L.M_XD2])
    row[L.M_YNR], row[L.M_YNI] = y.real, y.imag


def init_states(row: np.ndarray, v: complex, s: complex):
    """Steady-state machine states from the terminal voltage ``v`` and output power ``s``.

    Returns ``(x[6], vf0, tm0)``: states ``delta, omega, e1q, e1d, e2d, e2q``, the field
    voltage and the mechanical torque (system base) that hold them at rest.
    """
    ra, xl, xd, xq = row[L.M_RA], row[C_XL], row[L.M_XD], row[L.M_XQ]
    xd1 = row[L.M_XD1]
    i = np.conj(s / v)
    delta = cmath.phase(v + complex(ra, xq) * i)
    rot = cmath.exp(-1j * (delta - math.pi / 2))
    vdq, idq = v * rot, i * rot
    vd, vq, id_, iq = vdq.real, vdq.imag, idq.real, idq.imag
    e1q = vq + ra * iq + xd1 * id_
    e1d = (xq - row[L.M_XQ1]) * iq
    e2d = e1q - (xd1 - xl) * id_
    e2q = (xq - xl) * iq
    vf0 = e1q + (xd - xd1) * id_
    tm0 = (vq + ra * iq) * iq + (vd + ra * id_) * id_
    return np.array([delta, 1.0, e1q, e1d, e2d, e2q]), vf0, tm0


@jit(inline="always")
def internal_emf(x, g, mp):
    """Subtransient EMF behind ``ra + j*xd2`` in the network frame, and the rotation.

    Returns ``(E_net, rot)`` with ``rot = exp(-j*(delta - pi/2))`` (network to d-q frame).
    """
    gd1, gq1 = mp[g, L.M_GD1], mp[g, L.M_GQ1]
    psi2d = gd1 * x[g, L.X_E1Q] + (1.0 - gd1) * x[g, L.X_E2D]
    psi2q = gq1 * x[g, L.X_E1D] + (1.0 - gq1) * x[g, L.X_E2Q]
    # exp(j*(delta - pi/2)) = sin(delta) - j*cos(delta)
    sd, cd = math.sin(x[g, L.X_DELTA]), math.cos(x[g, L.X_DELTA])
    return complex(psi2q, psi2d) * complex(sd, -cd), complex(sd, cd)


@jit(inline="always")
def derivatives(x, dx, g, mp, id_, iq, te, pe, vt, online, vf, tm):
    """Write the six machine state derivatives into ``dx`` (``pe``, ``vt``, ``online`` unused:
    the machine signature of ``dgenv.sim.dispatch``)."""
    dx[g, L.X_DELTA] = 2.0 * math.pi * mp[g, L.M_FN] * (x[g, L.X_OMEGA] - 1.0)
    dx[g, L.X_OMEGA] = (tm - te - mp[g, L.M_D] * (x[g, L.X_OMEGA] - 1.0)) / mp[g, L.M_M]
    if mp[g, L.M_ISROU] == 0.0:
        dx[g, L.X_E1Q] = 0.0
        dx[g, L.X_E1D] = 0.0
        dx[g, L.X_E2D] = 0.0
        dx[g, L.X_E2Q] = 0.0
        return
    xl, xd, xq, xd1, xq1 = mp[g, C_XL], mp[g, L.M_XD], mp[g, L.M_XQ], mp[g, L.M_XD1], mp[g, L.M_XQ1]
    gd1, gq1, gd2, gq2 = mp[g, L.M_GD1], mp[g, L.M_GQ1], mp[g, C_GD2], mp[g, C_GQ2]
    e1q, e1d, e2d, e2q = x[g, L.X_E1Q], x[g, L.X_E1D], x[g, L.X_E2D], x[g, L.X_E2Q]
    xad_ifd = e1q + (xd - xd1) * (gd1 * id_ - gd2 * e2d + gd2 * e1q)
    xaq_i1q = e1d + (xq - xq1) * (gq2 * e1d - gq2 * e2q - gq1 * iq)
    dx[g, L.X_E1Q] = (vf - xad_ifd) / mp[g, L.M_TD10]
    dx[g, L.X_E1D] = -xaq_i1q / mp[g, L.M_TQ10]
    dx[g, L.X_E2D] = (-e2d + e1q - (xd1 - xl) * id_) / mp[g, L.M_TD20]
    dx[g, L.X_E2Q] = (-e2q + e1d + (xq1 - xl) * iq) / mp[g, L.M_TQ20]


@jit(inline="always")
def field_current(x, g, mp, id_):
    """``XadIfd``, the field current in the reactance-based per unit system (for EXST1's KC)."""
    if mp[g, L.M_ISROU] == 0.0:
        return 0.0
    gd1, gd2 = mp[g, L.M_GD1], mp[g, C_GD2]
    return x[g, L.X_E1Q] + (mp[g, L.M_XD] - mp[g, L.M_XD1]) * (gd1 * id_ - gd2 * x[g, L.X_E2D] + gd2 * x[g, L.X_E1Q])


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps (``dgenv.smallsignal``): state index within the block -> boolean mask (B, ng)
    from the batched family rows ``row``, machine rows ``mp`` and connection flags ``gon``."""
    on = np.ones(mp.shape[:2], dtype=bool)
    rou = mp[:, :, L.M_ISROU] != 0.0
    return {L.X_DELTA: on, L.X_OMEGA: on, L.X_E1Q: rou, L.X_E1D: rou, L.X_E2D: rou, L.X_E2Q: rou}


def init_synchronous(rec: dict, system, machine_row_fn, init_states_fn, x2_default: str) -> MachineInit:
    """``init_slot`` of a synchronous machine model with the given row builder, state
    initialisation and default negative-sequence reactance field."""
    row = machine_row_fn(rec, system.mva)
    v = system.pf.v[system.net.bus_index[rec["bus"]]]
    s = system.pf.gen_s[rec["gen"]]
    x, vf0, tm0 = init_states_fn(row, v, s)
    x2 = rec["x2"] if rec["x2"] >= 0 else rec[x2_default]
    x0 = rec["x0"] if rec["x0"] >= 0 else 0.5 * x2
    zb = system.mva / rec["Sn"]
    return MachineInit(row, x, s.real, (x2 * zb, x0 * zb, rec["grounded"] == 1), vf0=vf0, tm0=tm0, sn=rec["Sn"])


def init_slot(rec: dict, system) -> MachineInit:
    """The machine's slot at the power flow of ``system`` (``dgenv.sim.system``)."""
    return init_synchronous(rec, system, machine_row, init_states, X2_DEFAULT)
