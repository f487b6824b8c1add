"""ROWEN: Rowen's heavy-duty gas turbine prime mover, as used for the microturbine.

Sources: W. I. Rowen, "Simplified mathematical representations of heavy-duty gas turbines",
ASME J. Eng. Power 105 (1983) 865-869; PSS/E Model Library GAST2A (parameter names);
dissertation Fig. 3.2 and Table C.1 (values). The speed governor, temperature and
acceleration controls of Rowen's model are not part of the dissertation's microturbine: its
fuel demand ``Fd`` comes from the load-following PI (``lfpi.py``) or is held constant
(open loop). Per unit on the turbine rating ``Tn`` (MW), speed ``N = omega``::

    fuel command   wc = N * (K6 + K3*Fd) - KF*wf        K6: fuel at no load (Wmin = 0.23)
    valve          b*vp' = a*wc - c*vp                    a/(b*s + c)
    fuel system    TF*wf' = vp - wf
    combustor      ECR*cb' = wf - cb                      delay exp(-s*ECR), see below
    compressor     TCD*w2' = cb - w2
    torque         tm = af2 + bf2*w2 + cf2*(1 - N)        f2 = 1.3*(w2 - 0.23) + 0.5*(1 - N)

The combustion delay ``ECR`` (0.01 s) is represented by a first-order lag of the same time
constant: below 16 Hz the two differ by less than 0.07 in gain and 0.1 rad in phase, far from
the electromechanical dynamics studied, and the lag needs no delay buffer in a batched,
incrementally stepped simulation. ``ECR = 0`` removes the block.

Parameter row: the governor family's common columns (``layout.G_TYPE``, ``G_TM0``, ``G_KT``),
then ROWEN's own, named ``C_<field>`` here. A ROWEN row also holds the columns of the controller
that drives it (``lfpi.C_*``, ``rgov.C_*``), so ROWEN's columns lie apart from theirs.
"""

import numpy as np

from .. import layout as L
from ..jit import jit
from .base import Andes, Link, ModelSpec, Param

# ROWEN's own columns of the governor row, after the family's common ones (columns 13-25; 26-42
# are the controllers': LFPI 26-32 and 40-42, RGOV 33-39). C_FD0: the steady fuel demand, the
# reference of the open loop and of RGOV.
C_K6, C_K3, C_A, C_B, C_C, C_TF, C_KF, C_ECR, C_TCD, C_AF2, C_BF2, C_CF2, C_FD0 = range(13, 26)

# LFPI and RGOV read these columns when they are imported (their declarations name C_FD0) and
# ROWEN's equations call theirs, so they are imported once the columns exist.
from . import lfpi, rgov  # noqa: E402

SPEC = ModelSpec(
    name="ROWEN",
    group="governor",
    doc="Rowen gas-turbine prime mover (microturbine).",
    params=(
        Param("Tn", 0.0, "MW", "turbine rating (0: machine Sn)", low=0.0),
        Param("K6", 0.23, "pu", "fuel flow at no load (Wmin)", low=0.0, high=1.0),
        Param("K3", 0.77, "pu", "fuel demand scale", positive=True),
        Param("a", 1.0, "-", "valve positioner gain", positive=True),
        Param("b", 0.05, "s", "valve positioner time constant", positive=True),
        Param("c", 1.0, "-", "valve positioner constant", positive=True),
        Param("TF", 0.4, "s", "fuel system time constant", positive=True),
        Param("KF", 0.0, "pu", "fuel system feedback", low=0.0),
        Param("ECR", 0.01, "s", "combustion reaction delay", low=0.0),
        Param("TCD", 0.2, "s", "compressor discharge time constant", positive=True),
        Param("af2", -0.299, "pu", "torque function constant"),
        Param("bf2", 1.3, "pu", "torque function fuel gain", positive=True),
        Param("cf2", 0.5, "pu", "torque function speed gain"),
    ),
    links=(Link("syn", ("GENROU", "GENCLS"), "machine"),),
    family="gov",
    typed=True,
    columns={"K6": C_K6, "K3": C_K3, "a": C_A, "b": C_B, "c": C_C, "TF": C_TF,
             "KF": C_KF, "ECR": C_ECR, "TCD": C_TCD, "af2": C_AF2, "bf2": C_BF2,
             "cf2": C_CF2, "Fd0": C_FD0},
    states={0: "vp", 1: "wf", 2: "cb", 3: "w2"},
    lags=("TF", "ECR", "TCD"),
    time_constants=lambda row: [("B/C", row[C_B] / row[C_C])],
    andes=Andes(None),                 # not in ANDES 2.0.0
)


def governor_row(rec: dict, kt: float) -> np.ndarray:
    row = np.zeros(L.N_GOV)
    row[L.G_TYPE] = SPEC.code
    row[L.G_KT] = kt
    for col, key in ((C_K6, "K6"), (C_K3, "K3"), (C_A, "a"), (C_B, "b"),
                     (C_C, "c"), (C_TF, "TF"), (C_KF, "KF"), (C_ECR, "ECR"),
                     (C_TCD, "TCD"), (C_AF2, "af2"), (C_BF2, "bf2"), (C_CF2, "cf2")):
        row[col] = rec[key]
    return row


def init_states(row: np.ndarray, tm0_sys: float, name: str):
    """States ``[vp, wf, cb, w2, 0]`` holding ``tm0_sys``; sets the steady fuel demand ``Fd0``."""
    tm0 = tm0_sys / row[L.G_KT]
    w2 = (tm0 - row[C_AF2]) / row[C_BF2]
    vp = w2
    wc = row[C_C] * vp / row[C_A]
    fd0 = (wc + row[C_KF] * w2 - row[C_K6]) / row[C_K3]
    if not 0.0 <= fd0 <= 1.0 + 1e-12:
        raise ValueError(f"ROWEN {name}: initial torque {tm0:.4f} pu of Tn needs fuel demand {fd0:.4f}, "
                         "outside [0, 1]: the dispatch exceeds the turbine rating")
    row[C_FD0] = fd0
    return np.array([vp, w2, w2, w2, 0.0])


EXPONENTIAL_STATE = 4
"""The attached controller's integrator (index in the governor block), integrated exponentially
with LFPI's anti-windup rate as its linear part (``kernel._rk4``)."""


@jit(inline="always")
def exponential_rate(gp, g):
    """1/s: LFPI's anti-windup rate ``kw`` where an LFPI drives the row, else -1 (none)."""
    if gp[g, lfpi.C_ON] > 0.0:
        return gp[g, lfpi.C_KW]
    return -1.0


@jit(inline="always")
def derivatives(x, dx, g, gp, omega, pe, online):
    """ROWEN state derivatives, and its controller's: the fuel demand ``Fd`` comes from the LFPI
    (power PI while ``online``, speed mode while disconnected), from RGOV, or is the constant
    ``Fd0``. Returns the torque on the system base."""
    if gp[g, lfpi.C_ON] > 0.0:
        if online:
            fd, dxi = lfpi.output(x[g, L.X_GOV + 4], g, gp, pe)
        else:
            fd, dxi = lfpi.islanded_output(x[g, L.X_GOV + 4], g, gp, omega)
    elif gp[g, rgov.C_ON] > 0.0:
        fd, dxi = rgov.output(x[g, L.X_GOV + 4], gp, g, omega)
    else:
        fd, dxi = gp[g, C_FD0], 0.0
    dx[g, L.X_GOV + 4] = dxi
    wc = omega * (gp[g, C_K6] + gp[g, C_K3] * fd) - gp[g, C_KF] * x[g, L.X_GOV + 1]
    dx[g, L.X_GOV + 0] = (gp[g, C_A] * wc - gp[g, C_C] * x[g, L.X_GOV + 0]) / gp[g, C_B]
    dx[g, L.X_GOV + 1] = (x[g, L.X_GOV + 0] - x[g, L.X_GOV + 1]) / gp[g, C_TF]
    ecr = gp[g, C_ECR]
    if ecr > 0.0:
        dx[g, L.X_GOV + 2] = (x[g, L.X_GOV + 1] - x[g, L.X_GOV + 2]) / ecr
        cb = x[g, L.X_GOV + 2]
    else:
        dx[g, L.X_GOV + 2] = 0.0
        cb = x[g, L.X_GOV + 1]
    dx[g, L.X_GOV + 3] = (cb - x[g, L.X_GOV + 3]) / gp[g, C_TCD]
    tm = gp[g, C_AF2] + gp[g, C_BF2] * x[g, L.X_GOV + 3] + gp[g, C_CF2] * (1.0 - omega)
    return tm * gp[g, L.G_KT]


def rowen_power_lags(gov) -> float:
    """s: the lags of ROWEN's power path (valve B, fuel system TF, combustion ECR, compressor
    discharge TCD), summed: how fast a power reference of the turbine can be followed."""
    return float(gov[C_B] + gov[C_TF] + gov[C_ECR] + gov[C_TCD])


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: the combustor lag only with ECR > 0 (``dgenv.smallsignal``):
    state index within the block -> boolean mask (B, ng) from the batched family rows ``row``,
    machine rows ``mp`` and connection flags ``gon``."""
    on = np.ones(row.shape[:2], dtype=bool)
    return {0: on, 1: on, 2: row[:, :, C_ECR] > 0.0, 3: on}
