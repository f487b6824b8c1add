"""IEEEST: IEEE stabiliser with speed-deviation input (PSS/E IEEEST, ANDES IEEEST, MODE 1).

Source: PSS/E Model Library, IEEEST; ANDES ``andes/models/pss/ieeest.py``; it is the PSS of
the dissertation (Figs. 3.3, 3.5, 4.15): ``Ks * sTw/(1+sTw) * (1+sT1)/(1+sT2) * (1+sT3)/(1+sT4)``
with ``T5 = T6 = Tw``. Block diagram (the filter ``A1..A6`` must be 0 in this version)::

    u = omega - 1
    lead-lag 1: T2*z1' = u - z1,   y1 = (T1/T2)*u + (1 - T1/T2)*z1
    lead-lag 2: T4*z2' = y1 - z2,  y2 = (T3/T4)*y1 + (1 - T3/T4)*z2
    washout:    T6*w' = KS*y2 - w, vss = (T5/T6)*(KS*y2 - w)
    vs = clip(vss, LSMIN, LSMAX), and 0 when vt is outside [VCL, VCU]

A lead-lag with zero lag time constant passes its input through. The output ``vs`` adds
to the exciter's voltage error.

Three-parameter form (dissertation section 4.3.2: Ks, gamma, sigma; both lead-lags equal;
Tw fixed), mapped by :func:`from_ks_gamma_sigma`: the lead-lag ``(1+s*T1)/(1+s*T2)`` with
``T1 = gamma*T2`` has its largest phase lead ``asin((gamma-1)/(gamma+1))`` at
``sigma = 1/sqrt(T1*T2)`` rad/s, so ``T2 = 1/(sigma*sqrt(gamma))``, ``T1 = sqrt(gamma)/sigma``.

Parameter row: the stabiliser family has no common columns (its row width is
``layout.N_PSS``); every column is IEEEST's own, named ``C_<field>`` here (``C_ON``: in
service, the field ``u``).
"""

import math
from typing import Optional

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Andes, Link, ModelSpec, Param

# IEEEST's own columns of the stabiliser row (the whole row)
C_ON, C_T1, C_T2, C_T3, C_T4, C_T5, C_T6, C_KS, C_LSMAX, C_LSMIN, C_VCU, C_VCL = range(12)


def _check(r):
    if r["MODE"] != 1:
        return f"MODE {r['MODE']} not supported: only MODE 1 (rotor speed deviation)"
    if any(r[f"A{k}"] != 0 for k in range(1, 7)):
        return "filter constants A1..A6 must be 0 (the second-order filter is not modelled)"
    if r["T2"] == 0 and r["T1"] != 0 or r["T4"] == 0 and r["T3"] != 0:
        return "a lead-lag with zero lag time constant needs a zero lead time constant"
    if not r["LSMIN"] < r["LSMAX"]:
        return "LSMIN must be < LSMAX"
    return None


def _check_rows(p) -> Optional[str]:
    """What is wrong with stabiliser rows ``p`` (n, N_PSS) after ``set_param``, or None."""
    if np.any(p[:, C_T6] <= 0) or np.any(p[:, [C_T2, C_T4, C_T5]] < 0) or np.any(p[:, [C_T1, C_T3]] < 0):
        return "IEEEST: time constants must be >= 0 and T6 > 0"
    if np.any(p[:, C_LSMIN] >= p[:, C_LSMAX]):
        return "IEEEST: LSMIN must be < LSMAX"
    if np.any((p[:, C_T1] > 0) & (p[:, C_T2] == 0)) or np.any((p[:, C_T3] > 0) & (p[:, C_T4] == 0)):
        return "IEEEST: a lead (T1 or T3 > 0) needs its lag (T2 or T4) > 0, as the case loader requires"
    return None


SPEC = ModelSpec(
    name="IEEEST",
    group="pss",
    doc="IEEE stabiliser, speed input.",
    params=(Param("MODE", 1, "-", "input signal (1: rotor speed deviation)"),)
    + tuple(Param(f"A{k}", 0.0, "s", "filter time constant (must be 0)") for k in range(1, 7))
    + (
        Param("T1", 1.0, "s", "lead-lag 1 lead", low=0.0),
        Param("T2", 1.0, "s", "lead-lag 1 lag", low=0.0),
        Param("T3", 1.0, "s", "lead-lag 2 lead", low=0.0),
        Param("T4", 1.0, "s", "lead-lag 2 lag", low=0.0),
        Param("T5", 1.0, "s", "washout numerator", low=0.0),
        Param("T6", 1.0, "s", "washout time constant", positive=True),
        Param("KS", 1.0, "pu", "gain"),
        Param("LSMAX", 0.3, "pu", "output upper limit"),
        Param("LSMIN", -0.3, "pu", "output lower limit"),
        Param("VCU", 999.0, "pu", "terminal voltage above which the output is 0"),
        Param("VCL", -999.0, "pu", "terminal voltage below which the output is 0"),
    ),
    links=(Link("avr", ("SEXS", "EXST1"), "exciter it feeds"),),
    extra_check=_check,
    family="pss",
    columns={"T1": C_T1, "T2": C_T2, "T3": C_T3, "T4": C_T4, "T5": C_T5, "T6": C_T6, "KS": C_KS,
             "LSMAX": C_LSMAX, "LSMIN": C_LSMIN, "VCU": C_VCU, "VCL": C_VCL, "u": C_ON},
    states={0: "ll1", 1: "ll2", 2: "wo"},
    lags=("T2", "T4", "T6"),
    check_rows=_check_rows,
    andes=Andes("IEEEST", ('idx', 'u', 'name', 'avr', 'MODE', 'busr', 'busf', 'A1', 'A2', 'A3', 'A4',
                           'A5', 'A6', 'T1', 'T2', 'T3', 'T4', 'T5', 'T6', 'KS', 'LSMAX', 'LSMIN',
                           'VCU', 'VCL'),
                group="PSS", refs={"avr": "Exciter"}),
)


def pss_row(rec: dict) -> np.ndarray:
    row = np.zeros(L.N_PSS)
    row[C_ON] = 1.0
    for col, key in ((C_T1, "T1"), (C_T2, "T2"), (C_T3, "T3"), (C_T4, "T4"), (C_T5, "T5"),
                     (C_T6, "T6"), (C_KS, "KS"), (C_LSMAX, "LSMAX"), (C_LSMIN, "LSMIN"),
                     (C_VCU, "VCU"), (C_VCL, "VCL")):
        row[col] = rec[key]
    return row


def from_ks_gamma_sigma(ks: float, gamma: float, sigma: float, tw: float = 5.0) -> dict:
    """IEEEST fields for the three-parameter PSS (gain, lead ratio, centre frequency rad/s)."""
    if gamma <= 0 or sigma <= 0:
        raise ValueError(f"gamma and sigma must be > 0, got gamma={gamma}, sigma={sigma}")
    t2 = 1.0 / (sigma * math.sqrt(gamma))
    t1 = gamma * t2
    return {"KS": ks, "T1": t1, "T2": t2, "T3": t1, "T4": t2, "T5": tw, "T6": tw}


@jit(inline="always")
def _leadlag(u, z, t1, t2):
    if t2 > 0.0:
        r = t1 / t2
        return r * u + (1.0 - r) * z, (u - z) / t2
    return u, 0.0


@jit(inline="always")
def derivatives(x, dx, g, pp, omega, vt):
    """Stabiliser state derivatives; returns the output ``vs`` (0 when switched off)."""
    if pp[g, C_ON] == 0.0:
        dx[g, L.X_PSS + 0] = 0.0
        dx[g, L.X_PSS + 1] = 0.0
        dx[g, L.X_PSS + 2] = 0.0
        return 0.0
    y1, d1 = _leadlag(omega - 1.0, x[g, L.X_PSS + 0], pp[g, C_T1], pp[g, C_T2])
    y2, d2 = _leadlag(y1, x[g, L.X_PSS + 1], pp[g, C_T3], pp[g, C_T4])
    dx[g, L.X_PSS + 0] = d1
    dx[g, L.X_PSS + 1] = d2
    u = pp[g, C_KS] * y2
    t6 = pp[g, C_T6]
    dx[g, L.X_PSS + 2] = (u - x[g, L.X_PSS + 2]) / t6
    vss = pp[g, C_T5] / t6 * (u - x[g, L.X_PSS + 2])
    vss = min(max(vss, pp[g, C_LSMIN]), pp[g, C_LSMAX])
    if vt > pp[g, C_VCU] or vt < pp[g, C_VCL]:
        return 0.0
    return vss


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: in service, the lead-lags with a lag (``dgenv.smallsignal``):
    state index within the block -> boolean mask (B, ng) from the batched family rows ``row``,
    machine rows ``mp`` and connection flags ``gon``."""
    pon = row[:, :, C_ON] != 0.0
    return {0: pon & (row[:, :, C_T2] > 0.0), 1: pon & (row[:, :, C_T4] > 0.0), 2: pon}
