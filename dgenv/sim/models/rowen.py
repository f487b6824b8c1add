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
"""

import numpy as np

from .. import layout as L
from ..jit import jit
from . import lfpi, rgov
from .base import Andes, Link, ModelSpec, Param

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
    columns={"K6": L.G_RW_K6, "K3": L.G_RW_K3, "a": L.G_RW_A, "b": L.G_RW_B, "c": L.G_RW_C, "TF": L.G_RW_TF,
             "KF": L.G_RW_KF, "ECR": L.G_RW_ECR, "TCD": L.G_RW_TCD, "af2": L.G_RW_AF2, "bf2": L.G_RW_BF2,
             "cf2": L.G_RW_CF2, "Fd0": L.G_RW_FD0},
    states={0: "vp", 1: "wf", 2: "cb", 3: "w2"},
    lags=("TF", "ECR", "TCD"),
    time_constants=lambda row: [("B/C", row[L.G_RW_B] / row[L.G_RW_C])],
    andes=Andes(None),                 # not in ANDES 2.0.0
)


def governor_row(rec: dict, kt: float) -> np.ndarray:
    row = np.zeros(L.N_GOV)
    row[L.G_TYPE] = SPEC.code
    row[L.G_KT] = kt
    for col, key in ((L.G_RW_K6, "K6"), (L.G_RW_K3, "K3"), (L.G_RW_A, "a"), (L.G_RW_B, "b"),
                     (L.G_RW_C, "c"), (L.G_RW_TF, "TF"), (L.G_RW_KF, "KF"), (L.G_RW_ECR, "ECR"),
                     (L.G_RW_TCD, "TCD"), (L.G_RW_AF2, "af2"), (L.G_RW_BF2, "bf2"), (L.G_RW_CF2, "cf2")):
        row[col] = rec[key]
    return row


def init_states(row: np.ndarray, tm0_sys: float, name: str):
    """States ``[vp, wf, cb, w2, 0]`` holding ``tm0_sys``; sets the steady fuel demand ``Fd0``."""
    tm0 = tm0_sys / row[L.G_KT]
    w2 = (tm0 - row[L.G_RW_AF2]) / row[L.G_RW_BF2]
    vp = w2
    wc = row[L.G_RW_C] * vp / row[L.G_RW_A]
    fd0 = (wc + row[L.G_RW_KF] * w2 - row[L.G_RW_K6]) / row[L.G_RW_K3]
    if not 0.0 <= fd0 <= 1.0 + 1e-12:
        raise ValueError(f"ROWEN {name}: initial torque {tm0:.4f} pu of Tn needs fuel demand {fd0:.4f}, "
                         "outside [0, 1]: the dispatch exceeds the turbine rating")
    row[L.G_RW_FD0] = fd0
    return np.array([vp, w2, w2, w2, 0.0])


EXPONENTIAL_STATE = 4
"""The attached controller's integrator (index in the governor block), integrated exponentially
with LFPI's anti-windup rate as its linear part (``kernel._rk4``)."""


@jit(inline="always")
def exponential_rate(gp, g):
    """1/s: LFPI's anti-windup rate ``kw`` where an LFPI drives the row, else -1 (none)."""
    if gp[g, L.G_PI_ON] > 0.0:
        return gp[g, L.G_PI_KW]
    return -1.0


@jit(inline="always")
def derivatives(x, dx, g, gp, omega, pe, online):
    """ROWEN state derivatives, and its controller's: the fuel demand ``Fd`` comes from the LFPI
    (power PI while ``online``, speed mode while disconnected), from RGOV, or is the constant
    ``Fd0``. Returns the torque on the system base."""
    if gp[g, L.G_PI_ON] > 0.0:
        if online:
            fd, dxi = lfpi.output(x[g, L.X_GOV + 4], g, gp, pe)
        else:
            fd, dxi = lfpi.islanded_output(x[g, L.X_GOV + 4], g, gp, omega)
    elif gp[g, L.G_RG_ON] > 0.0:
        fd, dxi = rgov.output(x[g, L.X_GOV + 4], gp, g, omega)
    else:
        fd, dxi = gp[g, L.G_RW_FD0], 0.0
    dx[g, L.X_GOV + 4] = dxi
    wc = omega * (gp[g, L.G_RW_K6] + gp[g, L.G_RW_K3] * fd) - gp[g, L.G_RW_KF] * x[g, L.X_GOV + 1]
    dx[g, L.X_GOV + 0] = (gp[g, L.G_RW_A] * wc - gp[g, L.G_RW_C] * x[g, L.X_GOV + 0]) / gp[g, L.G_RW_B]
    dx[g, L.X_GOV + 1] = (x[g, L.X_GOV + 0] - x[g, L.X_GOV + 1]) / gp[g, L.G_RW_TF]
    ecr = gp[g, L.G_RW_ECR]
    if ecr > 0.0:
        dx[g, L.X_GOV + 2] = (x[g, L.X_GOV + 1] - x[g, L.X_GOV + 2]) / ecr
        cb = x[g, L.X_GOV + 2]
    else:
        dx[g, L.X_GOV + 2] = 0.0
        cb = x[g, L.X_GOV + 1]
    dx[g, L.X_GOV + 3] = (cb - x[g, L.X_GOV + 3]) / gp[g, L.G_RW_TCD]
    tm = gp[g, L.G_RW_AF2] + gp[g, L.G_RW_BF2] * x[g, L.X_GOV + 3] + gp[g, L.G_RW_CF2] * (1.0 - omega)
    return tm * gp[g, L.G_KT]


def rowen_power_lags(gov) -> float:
    """s: the lags of ROWEN's power path (valve B, fuel system TF, combustion ECR, compressor
    discharge TCD), summed: how fast a power reference of the turbine can be followed."""
    return float(gov[L.G_RW_B] + gov[L.G_RW_TF] + gov[L.G_RW_ECR] + gov[L.G_RW_TCD])


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: the combustor lag only with ECR > 0 (``dgenv.smallsignal``):
    state index within the block -> boolean mask (B, ng) from the batched family rows ``row``,
    machine rows ``mp`` and connection flags ``gon``."""
    on = np.ones(row.shape[:2], dtype=bool)
    return {0: on, 1: on, 2: row[:, :, L.G_RW_ECR] > 0.0, 3: on}
