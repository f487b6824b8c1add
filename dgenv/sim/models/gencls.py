"""GENCLS: classical machine, constant voltage magnitude behind the transient reactance.

Source: ANDES ``GENCLS`` (``andes/models/synchronous/gencls.py``); Anderson and Fouad,
*Power System Control and Stability*, ch. 2 (classical model). Equations::

    delta' = 2*pi*fn * (omega - 1)
    M * omega' = tm - te - D * (omega - 1)
    E' = |E'| * exp(j*delta) constant in magnitude, behind ra + j*xd1
    te = Re(E' * conj(I))

It runs on the GENROU kernel (``genrou.py``) with ``xd2 = xq = xd1`` and frozen flux states:
``psi2d = e1q = |E'|``, ``psi2q = 0``. Units as GENROU.
"""

import numpy as np

from .. import layout as L
from . import genrou
from .base import Andes, ModelSpec, Param

KERNEL = genrou
"""GENCLS runs on GENROU's compiled functions (``dgenv.sim.dispatch``)."""

X2_DEFAULT = "xd1"
"""The reactance a negative-sequence reactance ``x2 < 0`` (not given) defaults to."""

SPEC = ModelSpec(
    name="GENCLS",
    group="synchronous",
    doc="Classical machine model.",
    params=genrou.MACHINE_PARAMS + (Param("xd1", None, "pu", "transient reactance", positive=True),),
    links=genrou.MACHINE_LINKS,
    family="mach",
    typed=True,
    states={L.X_DELTA: "delta", L.X_OMEGA: "omega"},
    andes=Andes("GENCLS", genrou.ANDES_MACHINE_FIELDS, group="SynGen", refs=genrou.ANDES_MACHINE_REFS,
                adjust=genrou.andes_machine),
)


def machine_row(rec: dict, sb: float) -> np.ndarray:
    """GENROU-kernel parameter row for a classical machine, on the system base ``sb``."""
    zb = sb / rec["Sn"]
    row = np.zeros(L.N_MACH)
    row[L.M_M] = rec["M"] / zb
    row[L.M_D] = rec["D"] / zb
    row[L.M_RA] = rec["ra"] * zb
    x1 = rec["xd1"] * zb
    for col in (L.M_XD, L.M_XQ, L.M_XD1, L.M_XQ1, L.M_XD2):
        row[col] = x1
    row[L.M_TD10] = row[L.M_TQ10] = row[L.M_TD20] = row[L.M_TQ20] = 1.0
    row[L.M_FN] = rec["fn"]
    row[L.M_GD1] = row[L.M_GQ1] = 1.0
    row[L.M_ISROU] = 0.0
    row[L.M_KIND] = SPEC.code
    genrou.set_norton(row)
    return row


def init_states(row: np.ndarray, v: complex, s: complex):
    """Classical machine states from terminal voltage and power: ``(x[6], vf0, tm0)``."""
    ra, x1 = row[L.M_RA], row[L.M_XD1]
    i = np.conj(s / v)
    e = v + complex(ra, x1) * i
    tm0 = (e * np.conj(i)).real
    return np.array([np.angle(e), 1.0, abs(e), 0.0, 0.0, 0.0]), abs(e), tm0


def init_slot(rec: dict, system):
    """The machine's slot at the power flow of ``system`` (``dgenv.sim.system``)."""
    return genrou.init_synchronous(rec, system, machine_row, init_states, X2_DEFAULT)
