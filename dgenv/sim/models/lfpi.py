"""LFPI: the microturbine's load-following PI controller with anti-reset windup.

Source: dissertation section 4.2.2 and Fig. 4.1 (PI on the real-power error, output limited
to [umin, umax] = [0.001, 1] pu, anti-reset-windup gain ``kw = 1000*ki``); back-calculation
anti-windup as in Astrom and Hagglund, *Advanced PID Control* (2006), sec. 3.5. Per unit on
the turbine rating; it feeds the fuel demand ``Fd`` of a ROWEN prime mover::

    e = pref - pe                     pe: machine electrical power on the turbine base
    u_raw = kp*e + xi,  Fd = clip(u_raw, umin, umax)
    xi' = ki*e + kw*(Fd - u_raw)

``pref`` is the machine's power-flow dispatch unless changed.

**Disconnected (speed mode).** With its breaker open the unit has no electrical power to
follow, and the power loop would drive the fuel to ``umax`` and run the turbine up (to the
1.5 pu overspeed range within seconds). A microturbine's controller leaves grid-connected
(power) mode for stand-alone (speed) mode when its breaker opens; here the same integrator
state ``xi`` carries over (bumpless) and the loop becomes a proportional-integral speed
governor, Rowen's droop gain ``ws = W = 25`` (4 % droop; Rowen 1983, Fig. 1) with an integral
time ``wti`` that makes it isochronous, on a reference ``1 + wslip``::

    u = 1 + wslip - omega
    u_raw = ws*u + xi,  Fd = clip(u_raw, 0, umax)
    xi' = (ws/wti)*u + kw*(Fd - u_raw)

The lower limit is 0 here, not ``umin``: ROWEN's no-load fuel ``K6`` is the physical floor
(``Fd = 0`` gives zero torque at ``omega = 1``), and with ``umin = 0.001`` the unit could not
settle below 1.005 pu (0.3 Hz). Measured on ``ieee37_3mt`` (MT1 tripped at 124.6 kW, H = 1.5 s):
the speed peaks at 1.137 pu 1.7 s after the trip (the fuel system's 0.05 + 0.4 + 0.2 s of lags
against a full-load rejection), then falls with the fuel at its floor, where only the turbine's
speed term ``cf2 (1 - N)`` brakes it (about -0.026 pu torque at 1.13 pu): within 5 % after
23 s, settled on ``1 + wslip`` after about a minute. A tripped microturbine therefore cannot be
resynchronised within a 5 s episode; with a horizon of a minute or more it can. Before this
mode the power loop held the fuel at ``umax`` and the speed of a tripped unit grew without bound
(9e6 pu after 90 s: a disconnected machine does not stop a scenario).
The small offset ``wslip`` (0.003 pu = 0.18 Hz at 60 Hz, inside IEEE 1547-2018 Table 5's
0.3 Hz for units up to 500 kVA) is the synchroniser's slip: the unit's phase sweeps past the
grid's every 5.6 s, so a synchro-check can close. Closing the breaker returns to power mode
from the no-load fuel the speed loop settled on, and the power PI picks the load up again. The
back-calculation term makes the integrator stiff while the output is limited:
``xi' = -kw*xi + ...`` with ``kw`` = 858 1/s on ``ieee37_3mt``'s MT3, a 1.2 ms time constant,
which classical RK4 integrates stably only for ``dt*kw <= 2.78``. The kernel therefore
integrates ``xi`` with the exponential time-differencing form of RK4 (Cox and Matthews,
"Exponential time differencing for stiff systems", J. Comput. Phys. 176
(2002) 430-455, eqs. 26-29) with ``-kw`` as the linear part, in and out of saturation:
the relaxation at rate ``kw`` is then exact and unconditionally stable, a constant ``xi`` stays
constant to round-off (``N = kw*xi`` integrates back to ``xi``), and with ``kw*dt -> 0`` the
scheme is classical RK4. Checked against small-step runs in ``tests/test_engine.py``.

Parameter row: LFPI has no row of its own; it writes its columns, named ``C_<field>`` here
(``C_ON``: an LFPI drives the row, the field ``u``), into the governor row of the ROWEN it
drives, after the family's common columns and clear of ROWEN's (``rowen.C_*``), which it reads.
"""

from typing import Optional

import numpy as np

from .. import layout as L
from ..jit import jit
from . import rowen
from .base import Andes, Link, ModelSpec, Param, PowerReference

# LFPI's own columns of a ROWEN governor row (26-32, and 40-42 for the speed mode; ROWEN's are
# 13-25, RGOV's 33-39)
C_ON, C_KP, C_KI, C_KW, C_UMIN, C_UMAX, C_PREF = range(26, 33)
C_WS, C_WTI, C_WSLIP = range(40, 43)


def _check_rows(p) -> Optional[str]:
    """What is wrong with governor rows ``p`` (n, N_GOV) after ``set_param``, or None."""
    if np.any(p[:, C_UMIN] >= p[:, C_UMAX]):
        return "LFPI: umin must be < umax"
    if np.any(p[:, C_KW] < 0):
        return "LFPI: kw must be >= 0 (the anti-windup rate, 1/s)"
    if np.any(p[:, C_WS] <= 0) or np.any(p[:, C_WTI] <= 0):
        return "LFPI: ws and wti (speed mode while disconnected) must be > 0"
    return None


SPEC = ModelSpec(
    name="LFPI",
    group="controller",
    doc="Load-following PI with anti-reset windup (dissertation Fig. 4.1).",
    params=(
        Param("kp", None, "pu/pu", "proportional gain"),
        Param("ki", None, "1/s", "integral gain"),
        Param("kw", -1.0, "1/s", "anti-windup gain (negative: 1000*ki)"),
        Param("umin", 0.001, "pu", "output lower limit"),
        Param("umax", 1.0, "pu", "output upper limit"),
        Param("ws", 25.0, "pu/pu", "speed-mode gain while disconnected (1/droop)", positive=True),
        Param("wti", 2.0, "s", "speed-mode integral time while disconnected", positive=True),
        Param("wslip", 0.003, "pu", "speed-mode reference offset (synchroniser slip)", low=-0.05, high=0.05),
    ),
    links=(Link("gov", ("ROWEN",), "prime mover it drives"),),
    extra_check=lambda r: "umin must be < umax" if not r["umin"] < r["umax"] else None,
    family="gov",
    columns={"kp": C_KP, "ki": C_KI, "kw": C_KW, "umin": C_UMIN, "umax": C_UMAX,
             "pref": C_PREF, "u": C_ON, "ws": C_WS, "wti": C_WTI, "wslip": C_WSLIP},
    states={4: "xi"},
    check_rows=_check_rows,
    andes=Andes(None),                 # not in ANDES 2.0.0
    # the power set point; the lowest: ROWEN's steady power at fuel demand umin; ROWEN's power lags
    power_reference=PowerReference(C_PREF, lags=lambda g: rowen.rowen_power_lags(g),
                                   floor=lambda g: _umin_power(g),
                                   active=lambda g: bool(g[C_ON] > 0), ceiling=lambda g: _fuel_ceiling(g)),
)


def _fuel_ceiling(gov) -> tuple:
    """``(slope, intercept, umin, umax)``: ROWEN's steady fuel demand at rated speed for a power
    set point ``p`` is ``slope * p + intercept``; the PI's output limits."""
    k = (gov[rowen.C_C] / gov[rowen.C_A] + gov[rowen.C_KF]) / gov[rowen.C_BF2]
    return (float(k / gov[rowen.C_K3]), float((-gov[rowen.C_AF2] * k - gov[rowen.C_K6]) / gov[rowen.C_K3]),
            float(gov[C_UMIN]), float(gov[C_UMAX]))


def _umin_power(gov) -> float:
    """Power (pu of Tn) of the ROWEN at fuel demand ``umin`` and rated speed, in steady state."""
    a, c, kf = gov[rowen.C_A], gov[rowen.C_C], gov[rowen.C_KF]
    w2 = a * (gov[rowen.C_K6] + gov[rowen.C_K3] * gov[C_UMIN]) / (c + a * kf)
    return max(float(gov[rowen.C_AF2] + gov[rowen.C_BF2] * w2), 0.0)


def fill_row(row: np.ndarray, rec: dict) -> None:
    """Write the PI fields into a ROWEN governor row."""
    row[C_ON] = 1.0
    row[C_KP], row[C_KI] = rec["kp"], rec["ki"]
    row[C_KW] = rec["kw"] if rec["kw"] >= 0 else 1000.0 * abs(rec["ki"])
    row[C_UMIN], row[C_UMAX] = rec["umin"], rec["umax"]
    row[C_WS], row[C_WTI], row[C_WSLIP] = rec["ws"], rec["wti"], rec["wslip"]


def init_state(row: np.ndarray, pe0_sys: float, name: str) -> float:
    """Integrator state holding the ROWEN's steady fuel demand; sets ``pref``."""
    fd0 = row[rowen.C_FD0]
    if not row[C_UMIN] <= fd0 <= row[C_UMAX]:
        raise ValueError(f"LFPI {name}: steady fuel demand {fd0:.4f} outside [umin, umax]")
    row[C_PREF] = pe0_sys / row[L.G_KT]
    return fd0


@jit(inline="always")
def output(xi, g, gp, pe_sys):
    """Fuel demand and the integrator derivative: ``(Fd, xi')``."""
    e = gp[g, C_PREF] - pe_sys / gp[g, L.G_KT]
    u_raw = gp[g, C_KP] * e + xi
    fd = min(max(u_raw, gp[g, C_UMIN]), gp[g, C_UMAX])
    return fd, gp[g, C_KI] * e + gp[g, C_KW] * (fd - u_raw)


@jit(inline="always")
def islanded_output(xi, g, gp, omega):
    """Fuel demand and the integrator derivative in speed mode (breaker open): ``(Fd, xi')``."""
    u = 1.0 + gp[g, C_WSLIP] - omega
    ws = gp[g, C_WS]
    u_raw = ws * u + xi
    fd = min(max(u_raw, 0.0), gp[g, C_UMAX])
    return fd, ws / gp[g, C_WTI] * u + gp[g, C_KW] * (fd - u_raw)


def active_states(row, mp, gon) -> dict:
    """States the linearisation keeps: the integrator where an LFPI drives the row
    (``dgenv.smallsignal``): state index within the block -> boolean mask (B, ng) from the batched
    family rows ``row``, machine rows ``mp`` and connection flags ``gon``."""
    return {4: row[:, :, C_ON] > 0.0}


def reconcile(system, g: int, vt: float, pe: float) -> None:
    """Re-reference slot ``g``'s power set point to the dynamic network solution at t = 0."""
    if system.gov[g, C_ON] > 0:
        system.gov[g, C_PREF] = pe / system.gov[g, L.G_KT]
