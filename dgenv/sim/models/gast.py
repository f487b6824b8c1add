"""GAST: gas turbine-governor (PSS/E GAST, ANDES GAST), for cross-checks with ANDES.

Source: PSS/E Model Library, GAST; ANDES ``andes/models/governor/gast.py``. Per unit on the
turbine rating ``Tn`` (MW); the torque is converted to the system base by ``Tn/Sb``::

    wd = omega - 1
    pd = (pref - wd) / R,   pref = R * tm0
    v9 = AT + KT*(AT - LG3)
    T1*LAG' = min(pd, v9) - LAG,   LAG anti-windup in [VMIN, VMAX]
    T2*LG2' = LAG - LG2
    T3*LG3' = LG2 - LG3                (exhaust temperature measurement)
    tm = LG2 - Dt*wd

Parameter row: the governor family's common columns (``layout.G_TYPE``, ``G_TM0``, ``G_KT``),
then GAST's own, named ``C_<field>`` here (``C_KT`` is the temperature limiter gain ``KT``, not
the family's base factor ``layout.G_KT``).
"""

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Andes, Link, ModelSpec, Param, PowerReference

# GAST's own columns of the governor row, after the family's common ones (columns 3-12)
C_R, C_VMAX, C_VMIN, C_KT, C_AT, C_T1, C_T2, C_T3, C_DT, C_PREF = range(L.G_KT + 1, L.G_KT + 11)

SPEC = ModelSpec(
    name="GAST",
    group="governor",
    doc="Gas turbine-governor.",
    params=(
        Param("Tn", 0.0, "MW", "turbine rating (0: machine Sn)", low=0.0),
        Param("R", 0.05, "pu", "droop", positive=True),
        Param("VMAX", 1.2, "pu", "maximum valve position"),
        Param("VMIN", 0.0, "pu", "minimum valve position"),
        Param("KT", 2.0, "pu", "temperature limiter gain", low=0.0),
        Param("AT", 1.2, "pu", "ambient temperature load limit"),
        Param("T1", 0.4, "s", "valve time constant", positive=True),
        Param("T2", 0.1, "s", "turbine time constant", positive=True),
        Param("T3", 3.0, "s", "temperature measurement time constant", positive=True),
        Param("Dt", 0.0, "pu", "turbine damping"),
    ),
    links=(Link("syn", ("GENROU", "GENCLS"), "machine"),),
    extra_check=lambda r: "VMIN must be < VMAX" if not r["VMIN"] < r["VMAX"] else None,
    family="gov",
    typed=True,
    columns={"R": C_R, "VMAX": C_VMAX, "VMIN": C_VMIN, "KT": C_KT,
             "AT": C_AT, "T1": C_T1, "T2": C_T2, "T3": C_T3, "Dt": C_DT,
             "pref": C_PREF},
    states={0: "lag", 1: "lg2", 2: "lg3"},
    lags=("T1", "T2", "T3"),
    andes=Andes("GAST", ('idx', 'u', 'name', 'syn', 'Tn', 'wref0', 'R', 'VMAX', 'VMIN', 'KT', 'AT', 'T1',
                         'T2', 'T3', 'Dt'),
                group="TurbineGov", refs={"syn": "SynGen"}),
    # the load reference; the valve's lower limit VMIN through the droop R; the lags T1, T2
    power_reference=PowerReference(C_PREF, lags=lambda g: float(g[C_T1] + g[C_T2]),
                                   floor=lambda g: float(g[C_R] * g[C_VMIN])),
)


def governor_row(rec: dict, kt: float) -> np.ndarray:
    row = np.zeros(L.N_GOV)
    row[L.G_TYPE] = SPEC.code
    row[L.G_KT] = kt
    for col, key in ((C_R, "R"), (C_VMAX, "VMAX"), (C_VMIN, "VMIN"),
                     (C_KT, "KT"), (C_AT, "AT"), (C_T1, "T1"), (C_T2, "T2"),
                     (C_T3, "T3"), (C_DT, "Dt")):
        row[col] = rec[key]
    return row


def init_states(row: np.ndarray, tm0_sys: float, name: str):
    """States ``[LAG, LG2, LG3, 0, 0]`` holding ``tm0_sys`` (system base)."""
    tm0 = tm0_sys / row[L.G_KT]
    if not row[C_VMIN] <= tm0 <= row[C_VMAX]:
        raise ValueError(f"GAST {name}: initial power {tm0:.4f} pu outside [VMIN, VMAX]")
    if row[C_AT] + row[C_KT] * (row[C_AT] - tm0) < tm0:
        raise ValueError(f"GAST {name}: the temperature limit AT is below the initial power {tm0:.4f}")
    row[C_PREF] = tm0 * row[C_R]
    return np.array([tm0, tm0, tm0, 0.0, 0.0])


@jit(inline="always")
def derivatives(x, dx, g, gp, omega, pe, online):
    """GAST state derivatives; returns the mechanical torque on the system base."""
    wd = omega - 1.0
    pd = (gp[g, C_PREF] - wd) / gp[g, C_R]
    v9 = gp[g, C_AT] + gp[g, C_KT] * (gp[g, C_AT] - x[g, L.X_GOV + 2])
    f = (min(pd, v9) - x[g, L.X_GOV + 0]) / gp[g, C_T1]
    if ((x[g, L.X_GOV + 0] >= gp[g, C_VMAX] and f > 0.0)
            or (x[g, L.X_GOV + 0] <= gp[g, C_VMIN] and f < 0.0)):
        f = 0.0
    dx[g, L.X_GOV + 0] = f
    dx[g, L.X_GOV + 1] = (x[g, L.X_GOV + 0] - x[g, L.X_GOV + 1]) / gp[g, C_T2]
    dx[g, L.X_GOV + 2] = (x[g, L.X_GOV + 1] - x[g, L.X_GOV + 2]) / gp[g, C_T3]
    return (x[g, L.X_GOV + 1] - gp[g, C_DT] * wd) * gp[g, L.G_KT]


@jit(inline="always")
def clamp(x, g, gp):
    if x[g, L.X_GOV + 0] > gp[g, C_VMAX]:
        x[g, L.X_GOV + 0] = gp[g, C_VMAX]
    elif x[g, L.X_GOV + 0] < gp[g, C_VMIN]:
        x[g, L.X_GOV + 0] = gp[g, C_VMIN]


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps (``dgenv.smallsignal``): state index within the block -> boolean mask (B, ng)
    from the batched family rows ``row``, machine rows ``mp`` and connection flags ``gon``."""
    on = np.ones(row.shape[:2], dtype=bool)
    return {0: on, 1: on, 2: on}
