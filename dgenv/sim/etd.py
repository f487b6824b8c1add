"""Exponential time differencing for the RK4 step (Cox and Matthews, "Exponential time
differencing for stiff systems", J. Comput. Phys. 176 (2002) 430-455, ETDRK4).

A state ``u' = c*u + N(u)`` whose linear part ``c`` is stiff (an anti-windup gain of 1000/s
beside a 2 ms step) is stepped with the exponential form of RK4's four stages; with ``c = 0``
the weights are classical RK4's. Models declare such a state (``dgenv.sim.dispatch``:
``exponential_rate``, ``EXPONENTIAL_STATE``); ``kernel._rk4`` applies the weights.
"""

import math

from .jit import jit


@jit(inline="always")
def _phis(z):
    """``phi_1, phi_2, phi_3`` of ``z`` (``phi_k(z) = sum_j z**j/(j+k)!``); a series near 0."""
    if abs(z) < 0.25:
        p1, p2, p3 = 0.0, 0.0, 0.0
        term = 1.0
        fact1, fact2, fact3 = 1.0, 2.0, 6.0            # (j+1)!, (j+2)!, (j+3)! at j = 0
        for j in range(12):
            p1 += term / fact1
            p2 += term / fact2
            p3 += term / fact3
            term *= z
            fact1 *= j + 2
            fact2 *= j + 3
            fact3 *= j + 4
        return p1, p2, p3
    ez = math.exp(z)
    p1 = (ez - 1.0) / z
    p2 = (ez - 1.0 - z) / (z * z)
    p3 = (ez - 1.0 - z - 0.5 * z * z) / (z * z * z)
    return p1, p2, p3


@jit(inline="always")
def etd_coefficients(z, h):
    """ETDRK4 weights for the linear part ``c`` with ``z = c*h`` (``c = -kw``).

    Returns ``(exp(z), q, f1, f2, f3)``: the stages are ``a = exp(z/2)*u + q*N(u)`` (and alike
    for ``b``, ``c``), ``q = (h/2)*phi_1(z/2)``, and the step is ``exp(z)*u + h*(f1*N(u) +
    2*f2*(N(a) + N(b)) + f3*N(c))`` with ``f1 = phi_1 - 3 phi_2 + 4 phi_3``, ``f2 = phi_2 -
    2 phi_3``, ``f3 = -phi_2 + 4 phi_3`` (all 1/6 at ``z = 0``: classical RK4).
    """
    p1, p2, p3 = _phis(z)
    q1, _, _ = _phis(0.5 * z)
    return math.exp(z), 0.5 * h * q1, p1 - 3.0 * p2 + 4.0 * p3, p2 - 2.0 * p3, -p2 + 4.0 * p3
