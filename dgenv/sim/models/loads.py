"""Loads: the ANDES ``PQ`` model, constant power in the power flow, ZIP in the time domain.

In the time domain each load is split, as in ANDES's PQ configuration, into a constant
impedance share (``p2z``, ``q2z``), a constant current share (``p2i``, ``q2i``) and a constant
power share (``p2p``, ``q2q``), all referenced to the power-flow voltage ``V0``::

    P(V) = p0 * (p2p + p2i * V/V0 + p2z * (V/V0)^2)
    Q(V) = q0 * (q2q + q2i * V/V0 + q2z * (V/V0)^2)

The impedance share is stamped into the network admittance matrix (exact and linear). The
current and power shares are injections solved with the network at every evaluation. Below
``vmin`` (default 0.7 pu, PSS/E's PQBRAK-style) the current and power shares turn into
constant impedances at ``vmin`` so a fault cannot make them demand unbounded current.
Default: constant impedance (``p2z = q2z = 1``), the usual choice for transient stability of
distribution feeders (the dissertation does not state the feeder's load model). A PQ record
may carry its own shares (``p2p`` ... ``q2z``), e.g. a constant-power load behind converters (``p2p = q2q = 1``).
"""

import math

import numpy as np

from ..jit import jit
from .base import Andes, Link, ModelSpec, Param

PQ = ModelSpec(
    name="PQ",
    group="load",
    doc="Load: constant power in the power flow, ZIP in the time domain.",
    params=(
        Param("p0", None, "pu", "active power consumed"),
        Param("q0", None, "pu", "reactive power consumed"),
        Param("grounded", 0, "-", "1 for a grounded-wye load (zero-sequence path)", low=0, high=1),
    )
    + tuple(Param(k, -1.0, "-", f"this load's {k} share (-1: the case's dynamics.load)", high=1.0)
            for k in ("p2p", "p2i", "p2z", "q2q", "q2i", "q2z")),
    links=(Link("bus", ("Bus",), "bus"),),
    extra_check=lambda r: _check_own_shares(r),
    andes=Andes("PQ", ('idx', 'u', 'name', 'bus', 'Vn', 'p0', 'q0', 'vmax', 'vmin', 'owner'),
                group="StaticLoad", adjust=lambda rec, r, ctx: _andes(rec, r, ctx)),
)


def _andes(rec: dict, r: dict, ctx) -> None:
    """ANDES PQ of ``rec``: ``Vn`` = the bus ``Vn`` (kV); the powers are on the system base in
    ANDES already."""
    r["Vn"] = ctx.bus_vn.get(r["bus"], r.get("Vn", 110.0))

_SHARES = (("p2p", "p2i", "p2z"), ("q2q", "q2i", "q2z"))


def _check_own_shares(rec):
    for keys in _SHARES:
        own = [rec[k] for k in keys]
        if all(v < 0 for v in own):
            continue
        if any(v < 0 for v in own) or abs(sum(own) - 1.0) > 1e-9:
            return f"{'+'.join(keys)}: give all three, each >= 0, summing to 1 (or none)"
    return None


def load_weights(rec: dict, case_model: dict) -> dict:
    """The ZIP shares of one PQ record: its own when given, else the case's ``dynamics.load``."""
    out = {}
    for keys in _SHARES:
        own = rec[keys[0]] >= 0
        for k in keys:
            out[k] = rec[k] if own else case_model[k]
    return out

DEFAULT_LOAD_MODEL = {"p2p": 0.0, "p2i": 0.0, "p2z": 1.0, "q2q": 0.0, "q2i": 0.0, "q2z": 1.0, "vmin": 0.7}


def check_load_model(model: dict) -> dict:
    """Fill defaults and validate a load model dict; raise ValueError naming the bad key."""
    out = dict(DEFAULT_LOAD_MODEL)
    for key, value in model.items():
        if key not in out:
            raise ValueError(f"dynamics.load: unknown key {key!r} (known: {sorted(out)})")
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value):
            raise ValueError(f"dynamics.load.{key}: must be a finite number, got {value!r}")
        out[key] = float(value)
    for axis, keys in (("p", ("p2p", "p2i", "p2z")), ("q", ("q2q", "q2i", "q2z"))):
        if any(out[k] < 0 for k in keys) or abs(sum(out[k] for k in keys) - 1.0) > 1e-9:
            raise ValueError(f"dynamics.load: {'+'.join(keys)} must be >= 0 and sum to 1 for {axis}")
    if not 0.0 < out["vmin"] < 1.0:
        raise ValueError(f"dynamics.load.vmin: must be in (0, 1), got {out['vmin']}")
    return out


@jit(inline="always")
def _admittance_at(s_i, s_p, vmin):
    """``conj(s_i) / vmin + conj(s_p) / vmin^2``: the admittance of both shares at ``vmin``,
    divided part by part (the same bits as numba's complex-by-real division, and as CPython's;
    NumPy's complex scalars divide through a reciprocal, which rounds differently when the
    kernel runs uncompiled)."""
    vm2 = vmin * vmin
    return complex(s_i.real / vmin + s_p.real / vm2, -(s_i.imag / vmin) - s_p.imag / vm2)


@jit(inline="always")
def zip_injection(v, s_i, s_p, vmin):
    """Current injected into the network by the current and power shares of a load.

    ``v``: bus voltage phasor (pu); ``s_i = (p0*p2i + j q0*q2i) / V0`` and ``s_p = p0*p2p + j
    q0*q2p`` (pu). Returns the injected current (negative of the consumed current):
    ``-v (conj(s_i) / |v| + conj(s_p) / |v|^2)``, written without complex division.
    """
    m2 = v.real * v.real + v.imag * v.imag
    if m2 < vmin * vmin:
        # Below vmin both shares are constant impedances equal to their value at vmin.
        y = _admittance_at(s_i, s_p, vmin)
        return -y * v
    r = 1.0 / m2
    return -v * (s_i.conjugate() * math.sqrt(r) + s_p.conjugate() * r)


@jit(inline="always")
def zip_injection_jacobian(v, s_i, s_p, vmin):
    """:func:`zip_injection` and its real derivatives ``d(Re i, Im i)/d(Re v, Im v)``.

    Returns ``(i, j11, j12, j21, j22)``. The load current is not an analytic function of ``v``
    (it depends on ``|v|`` and ``conj(v)``), so the derivative is a real 2x2 map: the
    constant-current share turns with the voltage angle only (``di = j*i_c*dtheta``), the
    constant-power share follows ``conj(dv)`` (``di = conj(s_p)/conj(v)**2 * conj(dv)``), and
    below ``vmin`` both are the constant admittance ``-y``.
    """
    m2 = v.real * v.real + v.imag * v.imag
    if m2 < vmin * vmin:
        y = _admittance_at(s_i, s_p, vmin)
        return -y * v, -y.real, y.imag, -y.imag, -y.real
    r = 1.0 / m2
    ic = -s_i.conjugate() * v * math.sqrt(r)
    ip = -s_p.conjugate() * v * r
    b = 1j * ic
    a = s_p.conjugate() * (v * v) * (r * r)          # conj(s_p) / conj(v)^2
    j11 = -b.real * v.imag * r + a.real
    j12 = b.real * v.real * r + a.imag
    j21 = -b.imag * v.imag * r + a.imag
    j22 = b.imag * v.real * r - a.real
    return ic + ip, j11, j12, j21, j22
