"""TGOV1: steam turbine-governor (PSS/E TGOV1, ANDES TGOV1).

Source: PSS/E Model Library, TGOV1; IEEE Task Force on Turbine-Governor Modeling, "Dynamic
models for turbine-governors in power system studies", IEEE PES TR-1 (2013), sec. 2.1;
equations as implemented in ANDES 2.0 (``andes/models/governor/tgov1.py``). Per unit on the
turbine rating ``Tn`` (MW); the torque is converted to the system base by ``Tn/Sb``::

    wd = omega - 1
    pd = (pref - wd) / R,   pref = R * tm0
    T1*LAG' = pd - LAG,   LAG anti-windup in [VMIN, VMAX]       (valve)
    T3*LL' = LAG - LL,    y = (T2/T3)*LAG + (1 - T2/T3)*LL       (reheater lead-lag T2/T3)
    tm = y - Dt*wd

The anti-windup lag stops integrating at a limit when its input pushes outward and is clamped
to the limits after every step (ANDES ``LagAntiWindup``). Units: pu on ``Tn``, s.
"""

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Andes, Link, ModelSpec, Param, PowerReference

# columns of the governor row after the family's own (type, constant torque, base factor)
C_R, C_VMAX, C_VMIN, C_T1, C_T2, C_T3, C_DT, C_PREF = range(L.G_KT + 1, L.G_KT + 9)


def _power_lags(row) -> float:
    """s: the mean delay of the path from the reference to the torque, ``T1 + T3 - T2`` (the
    first moment of ``(1 + s T2) / ((1 + s T1)(1 + s T3))``), at least the valve's ``T1``."""
    return float(max(row[C_T1], row[C_T1] + row[C_T3] - row[C_T2]))


SPEC = ModelSpec(
    name="TGOV1",
    group="governor",
    doc="Steam turbine-governor.",
    params=(
        Param("Tn", 0.0, "MW", "turbine rating (0: machine Sn)", low=0.0),
        Param("R", 0.05, "pu", "droop", positive=True),
        Param("VMAX", 1.2, "pu", "maximum valve position"),
        Param("VMIN", 0.0, "pu", "minimum valve position"),
        Param("T1", 0.1, "s", "valve time constant", positive=True),
        Param("T2", 0.2, "s", "lead-lag lead time constant", low=0.0),
        Param("T3", 10.0, "s", "lead-lag lag time constant", positive=True),
        Param("Dt", 0.0, "pu", "turbine damping"),
    ),
    links=(Link("syn", ("GENROU", "GENCLS"), "machine"),),
    extra_check=lambda r: "VMIN must be < VMAX" if not r["VMIN"] < r["VMAX"] else None,
    family="gov",
    typed=True,
    columns={"R": C_R, "VMAX": C_VMAX, "VMIN": C_VMIN, "T1": C_T1, "T2": C_T2, "T3": C_T3, "Dt": C_DT,
             "pref": C_PREF},
    states={0: "lag", 1: "ll"},
    lags=("T1", "T3"),
    andes=Andes("TGOV1", ('idx', 'u', 'name', 'syn', 'Tn', 'wref0', 'R', 'VMAX', 'VMIN', 'T1', 'T2', 'T3', 'Dt'),
                group="TurbineGov", refs={"syn": "SynGen"}),
    # the load reference; the valve's lower limit VMIN through the droop R
    power_reference=PowerReference(C_PREF, lags=_power_lags, floor=lambda g: float(g[C_R] * g[C_VMIN])),
)


def governor_row(rec: dict, kt: float) -> np.ndarray:
    """Governor row: the type code, the turbine-to-system base factor ``kt`` and the fields."""
    row = np.zeros(L.N_GOV)
    row[L.G_TYPE] = SPEC.code
    row[L.G_KT] = kt
    for key, col in SPEC.columns.items():
        if key != "pref":
            row[col] = rec[key]
    return row


def init_states(row: np.ndarray, tm0_sys: float, name: str):
    """States ``[LAG, LL]`` holding ``tm0_sys`` (system base); sets the reference."""
    tm0 = tm0_sys / row[L.G_KT]
    if not row[C_VMIN] <= tm0 <= row[C_VMAX]:
        raise ValueError(f"TGOV1 {name}: initial power {tm0:.4f} pu of Tn outside [VMIN, VMAX]")
    row[C_PREF] = tm0 * row[C_R]
    return np.array([tm0, tm0])


@jit(inline="always")
def derivatives(x, dx, g, gp, omega, pe, online):
    """TGOV1 state derivatives; returns the mechanical torque on the system base."""
    wd = omega - 1.0
    pd = (gp[g, C_PREF] - wd) / gp[g, C_R]
    lag = x[g, L.X_GOV + 0]
    f = (pd - lag) / gp[g, C_T1]
    if (lag >= gp[g, C_VMAX] and f > 0.0) or (lag <= gp[g, C_VMIN] and f < 0.0):
        f = 0.0
    dx[g, L.X_GOV + 0] = f
    ll = x[g, L.X_GOV + 1]
    t3 = gp[g, C_T3]
    dx[g, L.X_GOV + 1] = (lag - ll) / t3
    r = gp[g, C_T2] / t3
    y = r * lag + (1.0 - r) * ll
    return (y - gp[g, C_DT] * wd) * gp[g, L.G_KT]


@jit(inline="always")
def clamp(x, g, gp):
    """Hold the valve state inside ``[VMIN, VMAX]`` (after each step)."""
    if x[g, L.X_GOV + 0] > gp[g, C_VMAX]:
        x[g, L.X_GOV + 0] = gp[g, C_VMAX]
    elif x[g, L.X_GOV + 0] < gp[g, C_VMIN]:
        x[g, L.X_GOV + 0] = gp[g, C_VMIN]


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps (``dgenv.smallsignal``): state index within the block ->
    boolean mask (B, ng)."""
    on = np.ones(row.shape[:2], dtype=bool)
    return {0: on, 1: on}
