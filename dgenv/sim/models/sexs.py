"""SEXS: simplified excitation system (PSS/E SEXS, ANDES SEXS).

Source: PSS/E Model Library, SEXS; ANDES ``andes/models/exciter/sexs.py``. Block diagram::

    vi = vref - vt + vs                     (vs: stabiliser output)
    lead-lag (1 + s*TA)/(1 + s*TB), TA = TATB*TB       state LL
    K/(1 + s*TE) with anti-windup limits [EMIN, EMAX]  state LAW = vf

Lead-lag realisation: ``TB*LL' = vi - LL``, ``y = TATB*vi + (1 - TATB)*LL``. The anti-windup
lag stops integrating at a limit when its input pushes outward and is clamped to the limits
after every step (ANDES ``LagAntiWindup``). Units: pu voltages, s.

Parameter row: the exciter family's common columns (``layout.E_TYPE``, ``E_VREF``, ``E_VF0``),
then SEXS's own, named ``C_<field>`` here.
"""

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Andes, Link, ModelSpec, Param

# SEXS's own columns of the exciter row, after the family's common ones (columns 3-8)
C_TATB, C_TB, C_K, C_TE, C_EMIN, C_EMAX = range(L.E_VF0 + 1, L.E_VF0 + 7)

SPEC = ModelSpec(
    name="SEXS",
    group="exciter",
    doc="Simplified excitation system.",
    params=(
        Param("TATB", 0.4, "-", "TA/TB, lead-lag ratio", low=0.0),
        Param("TB", 5.0, "s", "lead-lag lag time constant", positive=True),
        Param("K", 20.0, "pu", "gain", positive=True),
        Param("TE", 1.0, "s", "exciter time constant", positive=True),
        Param("EMIN", -99.0, "pu", "minimum field voltage"),
        Param("EMAX", 99.0, "pu", "maximum field voltage"),
    ),
    links=(Link("syn", ("GENROU", "GENCLS"), "machine"),),
    extra_check=lambda r: "EMIN must be < EMAX" if not r["EMIN"] < r["EMAX"] else None,
    family="exc",
    typed=True,
    columns={"TATB": C_TATB, "TB": C_TB, "K": C_K, "TE": C_TE,
             "EMIN": C_EMIN, "EMAX": C_EMAX, "vref": L.E_VREF},
    states={0: "ll", 1: "efd"},
    lags=("TE", "TB"),
    andes=Andes("SEXS", ('idx', 'u', 'name', 'syn', 'TATB', 'TB', 'K', 'TE', 'EMIN', 'EMAX'),
                group="Exciter", refs={"syn": "SynGen"}),
)


def exciter_row(rec: dict) -> np.ndarray:
    row = np.zeros(L.N_EXC)
    row[L.E_TYPE] = SPEC.code
    row[C_TATB], row[C_TB], row[C_K] = rec["TATB"], rec["TB"], rec["K"]
    row[C_TE], row[C_EMIN], row[C_EMAX] = rec["TE"], rec["EMIN"], rec["EMAX"]
    return row


def init_states(row: np.ndarray, vf0: float, vt0: float, xadifd0: float, name: str):
    """States ``[LL, LAW, 0, 0]`` and ``vref`` that hold ``vf0`` at terminal voltage ``vt0``
    (``xadifd0``, the field current, does not enter SEXS)."""
    if not row[C_EMIN] <= vf0 <= row[C_EMAX]:
        raise ValueError(f"SEXS {name}: initial field voltage {vf0:.4f} outside [EMIN, EMAX]")
    vi = vf0 / row[C_K]
    row[L.E_VREF] = vt0 + vi
    return np.array([vi, vf0, 0.0, 0.0])


@jit(inline="always")
def derivatives(x, dx, g, ep, mp, vt, vs, id_):
    """Exciter state derivatives; returns the field voltage ``vf``."""
    vi = ep[g, L.E_VREF] - vt + vs
    tatb = ep[g, C_TATB]
    dx[g, L.X_EXC + 0] = (vi - x[g, L.X_EXC + 0]) / ep[g, C_TB]
    y = tatb * vi + (1.0 - tatb) * x[g, L.X_EXC + 0]
    f = (ep[g, C_K] * y - x[g, L.X_EXC + 1]) / ep[g, C_TE]
    if ((x[g, L.X_EXC + 1] >= ep[g, C_EMAX] and f > 0.0)
            or (x[g, L.X_EXC + 1] <= ep[g, C_EMIN] and f < 0.0)):
        f = 0.0
    dx[g, L.X_EXC + 1] = f
    return x[g, L.X_EXC + 1]


@jit(inline="always")
def clamp(x, g, ep):
    """Hold the anti-windup state inside its limits (after each step)."""
    if x[g, L.X_EXC + 1] > ep[g, C_EMAX]:
        x[g, L.X_EXC + 1] = ep[g, C_EMAX]
    elif x[g, L.X_EXC + 1] < ep[g, C_EMIN]:
        x[g, L.X_EXC + 1] = ep[g, C_EMIN]


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps (``dgenv.smallsignal``): state index within the block -> boolean mask (B, ng)
    from the batched family rows ``row``, machine rows ``mp`` and connection flags ``gon``."""
    on = np.ones(row.shape[:2], dtype=bool)
    return {0: on, 1: on}
