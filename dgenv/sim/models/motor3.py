"""Motor3: third-order induction motor (transient EMF behind transient impedance).

Source: ANDES ``andes/models/motor/motorbase.py``, ``motor3.py`` (parameter names and
equations); the classical model of P. Kundur, *Power System Stability and Control* (1994),
sec. 7.2.6, and PST's ``mac_ind``. Per unit on the motor's ``Sn``; the simulator converts to
the system base. With ``wb = 2*pi*fn``::

    x0 = xs + xm                      open-circuit reactance
    x1 = xs + xr1*xm/(xr1 + xm)       transient reactance
    T10 = (xr1 + xm)/(wb*rr1)         open-circuit transient time constant
    vd + j*vq = j*V                   (the ANDES motor frame)
    vd = e1d + rs*Id - x1*Iq,  vq = e1q + rs*Iq + x1*Id        (Id, Iq consumed)
    e1d' = wb*slip*e1q - (e1d + (x0 - x1)*Iq)/T10
    e1q' = -wb*slip*e1d - (e1q - (x0 - x1)*Id)/T10
    te = e1d*Id + e1q*Iq
    2*Hm * slip' = tm - te,   tm = c1 + c2*w + c3*w^2,  w = 1 - slip

Initialisation (as PSS/E's CIM models and PST): the motor replaces the PQ load named in ``pq``:
its slip is the one at which it draws that load's active power at the power-flow voltage, the
load torque is scaled by ``tm(slip0) = te(slip0)``, and the difference between the load's and the
motor's reactive power stays as a constant-impedance shunt at the bus, so the power flow holds.
Differences from ANDES 2.0.0: ANDES writes ``tm = aa + bb*slip + c2*slip^2`` (``c2`` where the
expansion of ``c1 + c2*w + c3*w^2`` has ``c3``); here the expansion is used. ANDES also adds its
motor on top of the power-flow loads instead of replacing one.

In the simulator a motor occupies a machine slot: ``omega`` is its rotor speed (``1 - slip``),
``pe`` is negative (consumed power), ``delta`` stays 0. A stalled motor (speed near 0) is a
valid state, not a divergence.

Machine slot: the machine family's common columns (``layout.M_*``: ``ra = rs``, ``xd = x0``,
``xd2 = x1``, ``Td10 = T10``, the other reactances equal to ``x1``), then Motor3's own, the load
torque coefficients named ``C_<name>`` here; the states are the family's (``layout.X_OMEGA``,
``X_E1Q``, ``X_E1D``).
"""

import math

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Andes, Link, MachineInit, ModelSpec, Param

# Motor3's own columns of the machine row, after the family's common ones (columns 22-24): the
# load torque tm = TLA + TLB*slip + TLC*slip^2 on the system base, set at initialisation
C_TLA, C_TLB, C_TLC = range(L.M_KIND + 1, L.M_KIND + 4)

SPEC = ModelSpec(
    name="Motor3",
    group="motor",
    doc="Third-order induction motor.",
    params=(
        Param("Sn", None, "MVA", "rating", positive=True),
        Param("Vn", None, "kV", "rated voltage", positive=True),
        Param("fn", 60.0, "Hz", "rated frequency", positive=True),
        Param("rs", 0.01, "pu", "stator resistance", low=0.0),
        Param("xs", 0.15, "pu", "stator leakage reactance", positive=True),
        Param("rr1", 0.05, "pu", "rotor resistance", positive=True),
        Param("xr1", 0.15, "pu", "rotor leakage reactance", positive=True),
        Param("xm", 5.0, "pu", "magnetising reactance", positive=True),
        Param("Hm", 3.0, "s", "inertia constant", positive=True),
        Param("c1", 0.1, "pu", "load torque, constant part", low=0.0),
        Param("c2", 0.02, "pu", "load torque, part proportional to speed", low=0.0),
        Param("c3", 0.02, "pu", "load torque, part proportional to speed squared", low=0.0),
    ),
    links=(Link("bus", ("Bus",), "bus"), Link("pq", ("PQ",), "load the motor replaces")),
    extra_check=lambda r: "c1 + c2 + c3 must be > 0" if r["c1"] + r["c2"] + r["c3"] <= 0 else None,
    family="mach",
    typed=True,
    states={L.X_OMEGA: "omega", L.X_E1Q: "e1q", L.X_E1D: "e1d"},
    andes=Andes("Motor3", ('idx', 'u', 'name', 'bus', 'Sn', 'Vn', 'fn', 'rs', 'xs', 'rr1', 'xr1', 'rr2',
                           'xr2', 'xm', 'Hm', 'c1', 'c2', 'c3', 'zb'), group="Motor"),
)


def _steady_currents(v_motor: complex, slip: float, rs, x0, x1, t10, wb):
    """Steady state of the electrical equations: ``(e1d, e1q, Id, Iq)`` for a given slip."""
    a = np.array([
        [1.0, 0.0, rs, -x1],                       # vd = e1d + rs Id - x1 Iq
        [0.0, 1.0, x1, rs],                        # vq = e1q + rs Iq + x1 Id
        [-1.0 / t10, wb * slip, 0.0, -(x0 - x1) / t10],
        [-wb * slip, -1.0 / t10, (x0 - x1) / t10, 0.0],
    ])
    vdq = 1j * v_motor
    return np.linalg.solve(a, np.array([vdq.real, vdq.imag, 0.0, 0.0]))


def machine_row(rec: dict, sb: float) -> np.ndarray:
    """Machine-slot row of a motor on the system base ``sb`` (load torque set by init)."""
    zb = sb / rec["Sn"]
    row = np.zeros(L.N_MACH)
    xs, xm, xr1 = rec["xs"], rec["xm"], rec["xr1"]
    wb = 2 * math.pi * rec["fn"]
    row[L.M_KIND] = SPEC.code
    row[L.M_M] = 2 * rec["Hm"] / zb
    row[L.M_RA] = rec["rs"] * zb
    row[L.M_XD] = (xs + xm) * zb
    row[L.M_XD2] = (xs + xr1 * xm / (xr1 + xm)) * zb
    row[L.M_XD1] = row[L.M_XQ] = row[L.M_XQ1] = row[L.M_XD2]
    row[L.M_TD10] = (xr1 + xm) / (wb * rec["rr1"])
    row[L.M_TQ10] = row[L.M_TD20] = row[L.M_TQ20] = 1.0
    row[L.M_FN] = rec["fn"]
    row[L.M_GD1] = row[L.M_GQ1] = 1.0
    y = 1.0 / complex(row[L.M_RA], row[L.M_XD2])
    row[L.M_YNR], row[L.M_YNI] = y.real, y.imag
    return row


def init_states(row: np.ndarray, rec: dict, v: complex, p0: float, name: str):
    """States, scaled load torque and reactive power of a motor drawing ``p0`` at voltage ``v``.

    Returns ``(x[6], q_motor)`` on the system base; fills the load-torque columns of ``row``.
    """
    rs, x0, x1, t10 = row[L.M_RA], row[L.M_XD], row[L.M_XD2], row[L.M_TD10]
    wb = 2 * math.pi * row[L.M_FN]

    def power(s):
        e1d, e1q, id_, iq = _steady_currents(v, s, rs, x0, x1, t10, wb)
        vdq = 1j * v
        return vdq.real * id_ + vdq.imag * iq

    grid = np.linspace(1e-6, 1.0, 4001)
    pw = np.array([power(s) for s in grid])
    k = int(np.argmax(pw >= p0)) if np.any(pw >= p0) else -1
    if p0 <= 0 or k <= 0:
        raise ValueError(f"Motor3 {name}: cannot draw {p0:.4f} pu at {abs(v):.4f} pu (pull-out power "
                         f"{pw.max():.4f} pu on the system base); enlarge Sn or lower the load")
    lo, hi = grid[k - 1], grid[k]
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if power(mid) < p0 else (lo, mid)
    s0 = 0.5 * (lo + hi)
    e1d, e1q, id_, iq = _steady_currents(v, s0, rs, x0, x1, t10, wb)
    vdq = 1j * v
    q = vdq.imag * id_ - vdq.real * iq
    te = e1d * id_ + e1q * iq
    w = 1.0 - s0
    shape = rec["c1"] + rec["c2"] * w + rec["c3"] * w * w
    k_t = te / shape
    # c1 + c2 (1 - s) + c3 (1 - s)^2 = (c1 + c2 + c3) - (c2 + 2 c3) s + c3 s^2
    row[C_TLA] = k_t * (rec["c1"] + rec["c2"] + rec["c3"])
    row[C_TLB] = -k_t * (rec["c2"] + 2 * rec["c3"])
    row[C_TLC] = k_t * rec["c3"]
    return np.array([0.0, w, e1q, e1d, 0.0, 0.0]), q


@jit(inline="always")
def internal_emf(x, g, mp):
    """EMF behind the transient impedance in the network frame, and the rotation to the motor's
    d-q frame: ``(e1q - j*e1d, j)`` (the motor frame is the network frame turned by 90 degrees,
    ``vd + j*vq = j*V``; :func:`dgenv.sim.models.genrou.internal_emf` at ``delta = 0`` with
    ``gd1 = gq1 = 1``, without its trigonometry)."""
    return complex(x[g, L.X_E1Q], -x[g, L.X_E1D]), 1j


@jit(inline="always")
def derivatives(x, dx, g, mp, id_gen, iq_gen, te, pe, vt, online, vf, tm):
    """Motor state derivatives from the injected (generator-convention) d-q currents (the other
    arguments, the machine signature of ``dgenv.sim.dispatch``, are unused)."""
    id_ = -id_gen
    iq = -iq_gen
    e1d, e1q = x[g, L.X_E1D], x[g, L.X_E1Q]
    s = 1.0 - x[g, L.X_OMEGA]
    wb = 2.0 * math.pi * mp[g, L.M_FN]
    t10 = mp[g, L.M_TD10]
    dxx = mp[g, L.M_XD] - mp[g, L.M_XD2]
    te = e1d * id_ + e1q * iq
    tm = mp[g, C_TLA] + mp[g, C_TLB] * s + mp[g, C_TLC] * s * s
    dx[g, L.X_DELTA] = 0.0
    dx[g, L.X_OMEGA] = (te - tm) / mp[g, L.M_M]
    dx[g, L.X_E1D] = wb * s * e1q - (e1d + dxx * iq) / t10
    dx[g, L.X_E1Q] = -wb * s * e1d - (e1q - dxx * id_) / t10


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: speed and transient EMF (``dgenv.smallsignal``): state index
    within the block -> boolean mask (B, ng) from the batched family rows ``row``, machine rows
    ``mp`` and connection flags ``gon``."""
    on = np.ones(mp.shape[:2], dtype=bool)
    return {L.X_OMEGA: on, L.X_E1Q: on, L.X_E1D: on}


def init_slot(rec: dict, system) -> MachineInit:
    """The motor's slot at the power flow of ``system``: it takes over the PQ load it names; the
    part of that load's reactive power the motor does not draw stays as an admittance."""
    pq = system.case.find("PQ", rec["pq"])
    if pq["bus"] != rec["bus"]:
        raise ValueError(f"Motor3 {rec['idx']}: its load {rec['pq']!r} is at bus {pq['bus']}, not {rec['bus']}")
    v = system.pf.v[system.net.bus_index[rec["bus"]]]
    row = machine_row(rec, system.mva)
    x, q_motor = init_states(row, rec, v, pq["p0"], rec["idx"])
    return MachineInit(row, x, -pq["p0"], (row[L.M_XD2], row[L.M_XD2], False),
                       shunt=-1j * (pq["q0"] - q_motor) / abs(v) ** 2, replaces=rec["pq"])
