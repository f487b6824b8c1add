"""RGOV: Rowen's speed governor for a gas turbine (droop or isochronous), feeding a ROWEN.

Source: W. I. Rowen, "Simplified mathematical representations of heavy-duty gas turbines",
ASME J. Eng. Power 105 (1983), Fig. 1 (speed governor ``W (X s + 1)/(Y s + Z)``; ``Z = 1`` droop
governor with droop ``1/W``, ``Z = 0`` isochronous); PSS/E GAST2A's governor block (same names).
Used where the turbine must hold the frequency of an island, as the ship's gas turbines (chapter
5, Fig. 5.5). Per unit on the turbine rating::

    u = 1 - omega                                   speed error (reference 1 pu)
    W (X s + 1)/(Y s + Z) = W X / Y + W (1 - X Z / Y)/(Y s + Z)
    Y z' = W (1 - X Z / Y) u - Z z,   y = (W X / Y) u + z
    Fd = clip(Fd0 + y, fmin, fmax)                  fuel demand to the ROWEN

``Fd0`` is the steady fuel demand of the initial dispatch (the load reference).

Parameter row: RGOV has no row of its own; it writes its columns, named ``C_<field>`` here
(``C_ON``: an RGOV drives the row), into the governor row of the ROWEN it drives, after the
family's common columns and clear of ROWEN's (``rowen.C_*``; ``Fd0`` is ``rowen.C_FD0``).
"""

from ..jit import jit
from . import rowen
from .base import Link, ModelSpec, Param, PowerReference

# RGOV's own columns of a ROWEN governor row (33-39; ROWEN's are 13-25, LFPI's 26-32 and 40-42)
C_ON, C_W, C_X, C_Y, C_Z, C_FMIN, C_FMAX = range(33, 40)

SPEC = ModelSpec(
    name="RGOV",
    group="controller",
    doc="Rowen speed governor (droop W, lead X, lag Y, Z = 1 droop / 0 isochronous).",
    params=(
        Param("W", 25.0, "pu/pu", "governor gain (1/droop)", positive=True),
        Param("X", 0.0, "s", "governor lead time constant", low=0.0),
        Param("Y", 0.05, "s", "governor lag time constant", positive=True),
        Param("Z", 1.0, "-", "1: droop governor, 0: isochronous", low=0.0, high=1.0),
        Param("fmin", 0.0, "pu", "minimum fuel demand"),
        Param("fmax", 1.5, "pu", "maximum fuel demand"),
    ),
    links=(Link("gov", ("ROWEN",), "prime mover it drives"),),
    extra_check=lambda r: "fmin must be < fmax" if not r["fmin"] < r["fmax"] else None,
    family="gov",
    columns={"W": C_W, "X": C_X, "Y": C_Y, "Z": C_Z, "fmin": C_FMIN, "fmax": C_FMAX,
             "Fd0": rowen.C_FD0},
    states={4: "z"},
    # the no-load fuel demand Fd0 (its output's reference); the lowest: fmin; ROWEN's power lags
    power_reference=PowerReference(rowen.C_FD0, lags=lambda g: rowen.rowen_power_lags(g),
                                   floor=lambda g: max(float(g[C_FMIN]), 0.0),
                                   active=lambda g: bool(g[C_ON] > 0)),
)


def fill_row(row, rec: dict) -> None:
    """Write the governor fields into a ROWEN governor row."""
    row[C_ON] = 1.0
    for col, key in ((C_W, "W"), (C_X, "X"), (C_Y, "Y"), (C_Z, "Z"),
                     (C_FMIN, "fmin"), (C_FMAX, "fmax")):
        row[col] = rec[key]


def init_state(row, pe0_sys: float, name: str) -> float:
    """Initial lag state: 0 (the governor adds nothing to the steady fuel demand ``Fd0``)."""
    return 0.0


@jit(inline="always")
def output(z, gp, g, omega):
    """Fuel demand and the lag-state derivative: ``(Fd, z')``."""
    u = 1.0 - omega
    w, xx, y, zz = gp[g, C_W], gp[g, C_X], gp[g, C_Y], gp[g, C_Z]
    out = w * xx / y * u + z
    fd = min(max(gp[g, rowen.C_FD0] + out, gp[g, C_FMIN]), gp[g, C_FMAX])
    return fd, (w * (1.0 - xx * zz / y) * u - zz * z) / y


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: the lag where an RGOV drives the row (``dgenv.smallsignal``):
    state index within the block -> boolean mask (B, ng) from the batched family rows ``row``,
    machine rows ``mp`` and connection flags ``gon``."""
    return {4: row[:, :, C_ON] > 0.0}
