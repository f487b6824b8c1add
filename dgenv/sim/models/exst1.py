"""EXST1: IEEE ST1A static exciter, potential-source controlled rectifier (PSS/E EXST1).

Source: PSS/E Model Library, EXST1; IEEE Std 421.5 type ST1A; parameter names as ANDES
``andes/models/exciter/exst1.py``. Block diagram::

    TR*vm' = vt - vm                              voltage transducer
    vi = vref - vm - vF + vs,  clipped to [VIMIN, VIMAX]
    lead-lag (1 + s*TC)/(1 + s*TB)                state LL
    TA*vr' = KA*y - vr                            regulator
    vf = clip(vr, vt*VRMIN, vt*VRMAX - KC*XadIfd) field voltage (output limit)
    TF*w' = vf - w,  vF = KF/TF*(vf - w)          rate feedback KF*s/(1 + s*TF)

Difference from ANDES 2.0, on purpose: ANDES applies the output limiter to the rate-feedback
signal, so with KF = 0 its ceiling is never enforced; here the ceiling limits the
field voltage as in PSS/E. The two agree whenever the limits are not reached. ``TR`` or
``TB`` equal to 0 bypass their block. Units: pu, s.

Parameter row: the exciter family's common columns (``layout.E_TYPE``, ``E_VREF``, ``E_VF0``),
then EXST1's own, named ``C_<field>`` here.
"""

import numpy as np

from .. import layout as L
from ..jit import jit
from . import genrou
from .base import Andes, Link, ModelSpec, Param

# EXST1's own columns of the exciter row, after the family's common ones (columns 9-20; SEXS,
# the other exciter, uses 3-8)
C_TR, C_VIMAX, C_VIMIN, C_TC, C_TB, C_KA, C_TA, C_VRMAX, C_VRMIN, C_KC, C_KF, C_TF = range(9, 21)

SPEC = ModelSpec(
    name="EXST1",
    group="exciter",
    doc="IEEE ST1A static exciter.",
    params=(
        Param("TR", 0.01, "s", "measurement time constant", low=0.0),
        Param("VIMAX", 0.2, "pu", "max input error"),
        Param("VIMIN", 0.0, "pu", "min input error"),
        Param("TC", 1.0, "s", "lead-lag lead time constant", low=0.0),
        Param("TB", 1.0, "s", "lead-lag lag time constant", low=0.0),
        Param("KA", 80.0, "pu", "regulator gain", positive=True),
        Param("TA", 0.05, "s", "regulator time constant", positive=True),
        Param("VRMAX", 8.0, "pu", "max output"),
        Param("VRMIN", -3.0, "pu", "min output"),
        Param("KC", 0.2, "pu", "rectifier loading factor", low=0.0),
        Param("KF", 0.1, "pu", "rate feedback gain", low=0.0),
        Param("TF", 1.0, "s", "rate feedback time constant", positive=True),
    ),
    links=(Link("syn", ("GENROU", "GENCLS"), "machine"),),
    extra_check=lambda r: (
        "VIMIN must be < VIMAX" if not r["VIMIN"] < r["VIMAX"]
        else ("VRMIN must be < VRMAX" if not r["VRMIN"] < r["VRMAX"]
              else ("TB = 0 requires TC = 0" if r["TB"] == 0 and r["TC"] != 0 else None))
    ),
    family="exc",
    typed=True,
    columns={"TR": C_TR, "VIMAX": C_VIMAX, "VIMIN": C_VIMIN, "TC": C_TC,
             "TB": C_TB, "KA": C_KA, "TA": C_TA, "VRMAX": C_VRMAX,
             "VRMIN": C_VRMIN, "KC": C_KC, "KF": C_KF, "TF": C_TF, "vref": L.E_VREF},
    states={0: "vm", 1: "ll", 2: "vr", 3: "wf"},
    lags=("TR", "TB", "TA", "TF"),
    andes=Andes("EXST1", ('idx', 'u', 'name', 'syn', 'TR', 'VIMAX', 'VIMIN', 'TC', 'TB', 'KA', 'TA',
                          'VRMAX', 'VRMIN', 'KC', 'KF', 'TF'),
                group="Exciter", refs={"syn": "SynGen"}, adjust=lambda rec, r, ctx: _andes(rec, r, ctx)),
)


def _andes(rec: dict, r: dict, ctx) -> None:
    """ANDES EXST1 of ``rec``. ANDES requires ``TF != 0``; with ``KF = 0`` the rate feedback is
    zero whatever ``TF`` is, so ``KF = TF = 0`` is written ``TF = 1`` s (exact); ``TF = 0`` with
    ``KF != 0`` has no ANDES equivalent (``ValueError``). ANDES 2.0.0 applies the output limit
    to the rate-feedback signal, so with ``KF = 0`` it never enforces ``VRMAX/VRMIN``: a
    warning says so."""
    kf, tf = float(r.get("KF", 0.1)), float(r.get("TF", 1.0))
    if tf == 0.0:
        if kf != 0.0:
            raise ValueError(f"{ctx.where}: TF = 0 with KF = {kf} has no ANDES equivalent")
        r["TF"] = 1.0
    if kf == 0.0:
        ctx.warnings.append(f"{ctx.where}: KF = 0, so ANDES 2.0.0 never enforces VRMAX/VRMIN "
                            "(its output limiter acts on the rate-feedback signal)")


def exciter_row(rec: dict) -> np.ndarray:
    row = np.zeros(L.N_EXC)
    row[L.E_TYPE] = SPEC.code
    for col, key in ((C_TR, "TR"), (C_VIMAX, "VIMAX"), (C_VIMIN, "VIMIN"),
                     (C_TC, "TC"), (C_TB, "TB"), (C_KA, "KA"), (C_TA, "TA"),
                     (C_VRMAX, "VRMAX"), (C_VRMIN, "VRMIN"), (C_KC, "KC"),
                     (C_KF, "KF"), (C_TF, "TF")):
        row[col] = rec[key]
    return row


def init_states(row: np.ndarray, vf0: float, vt0: float, xadifd0: float, name: str):
    """States ``[vm, LL, vr, w]`` and ``vref`` holding ``vf0`` at ``vt0``."""
    lo = vt0 * row[C_VRMIN]
    hi = vt0 * row[C_VRMAX] - row[C_KC] * xadifd0
    if not lo <= vf0 <= hi:
        raise ValueError(f"EXST1 {name}: initial field voltage {vf0:.4f} outside its limits [{lo:.4f}, {hi:.4f}]")
    y = vf0 / row[C_KA]
    if not row[C_VIMIN] <= y <= row[C_VIMAX]:
        raise ValueError(f"EXST1 {name}: initial regulator input {y:.4f} outside [VIMIN, VIMAX]")
    row[L.E_VREF] = vt0 + y
    return np.array([vt0, y, vf0, vf0])


@jit(inline="always")
def derivatives(x, dx, g, ep, mp, vt, vs, id_):
    """Exciter state derivatives; returns the field voltage ``vf`` (the rectifier's commutation
    term ``KC`` reads the machine's field current from its d-axis current ``id_``)."""
    xadifd = genrou.field_current(x, g, mp, id_)
    tr = ep[g, C_TR]
    if tr > 0.0:
        vm = x[g, L.X_EXC + 0]
        dx[g, L.X_EXC + 0] = (vt - vm) / tr
    else:
        vm = vt
        dx[g, L.X_EXC + 0] = 0.0
    vf = min(max(x[g, L.X_EXC + 2], vt * ep[g, C_VRMIN]), vt * ep[g, C_VRMAX] - ep[g, C_KC] * xadifd)
    tf, kf = ep[g, C_TF], ep[g, C_KF]
    vfb = kf / tf * (vf - x[g, L.X_EXC + 3])
    dx[g, L.X_EXC + 3] = (vf - x[g, L.X_EXC + 3]) / tf
    vi = min(max(ep[g, L.E_VREF] - vm - vfb + vs, ep[g, C_VIMIN]), ep[g, C_VIMAX])
    tb = ep[g, C_TB]
    if tb > 0.0:
        dx[g, L.X_EXC + 1] = (vi - x[g, L.X_EXC + 1]) / tb
        r = ep[g, C_TC] / tb
        y = r * vi + (1.0 - r) * x[g, L.X_EXC + 1]
    else:
        dx[g, L.X_EXC + 1] = 0.0
        y = vi
    dx[g, L.X_EXC + 2] = (ep[g, C_KA] * y - x[g, L.X_EXC + 2]) / ep[g, C_TA]
    return vf


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: the voltage transducer with TR > 0, the lead-lag with TB > 0
    (``dgenv.smallsignal``): state index within the block -> boolean mask (B, ng) from the batched
    family rows ``row``, machine rows ``mp`` and connection flags ``gon``."""
    on = np.ones(row.shape[:2], dtype=bool)
    return {0: row[:, :, C_TR] > 0.0, 1: row[:, :, C_TB] > 0.0, 2: on, 3: on}
