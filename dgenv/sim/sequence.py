"""Negative- and zero-sequence networks, and the positive-sequence shunt of an unbalanced fault.

Source: the symmetrical-component method (Fortescue 1918); fault connections as in Anderson,
*Analysis of Faulted Power Systems* (IEEE Press, 1995), ch. 3, and Grainger and Stevenson,
*Power System Analysis* (1994), ch. 12. A positive-sequence simulation represents an unbalanced
fault at bus k exactly (for the linear network seen by the subtransient sources) by a shunt
impedance ``Z_D`` at k built from the negative- and zero-sequence Thevenin impedances ``Z2``,
``Z0`` at k and the fault impedance ``Zf``::

    code 0, three-phase to ground    Z_D = Zf
    code 1, line to ground           Z_D = Z2 + Z0 + 3 Zf
    code 2, line-line to ground      Z_D = Z2 || (Z0 + 3 Zf)
    code 3, line to line             Z_D = Z2 + Zf

Sequence networks (defaults in the model specifications, documented in docs/simulator.md):
- negative: lines and transformers as in the positive sequence (phase shifts reversed), shunts,
  loads as their constant-impedance equivalent at the power-flow voltage, machines as
  ``1/(ra + j*x2)`` to ground, the infinite bus solidly grounded (an ideal source has no
  negative-sequence voltage);
- zero: lines with ``r0, x0, b0``; transformers by their connection ``CC`` (1 series path,
  2 or 3 a shunt path on the grounded-wye side only, 4 no path); machines and loads only when
  ``grounded``; the infinite bus grounded. A fault bus with no zero-sequence path to ground has
  ``Z0 = inf`` (a line-to-ground fault then draws no current).
"""

from __future__ import annotations

import numpy as np

from . import layout as L
from .blas import one_thread

FAULT_CODES = {0: "three-phase to ground", 1: "line to ground", 2: "line-line to ground", 3: "line to line"}


def _thevenin(y: np.ndarray, grounded_nodes: np.ndarray, k: int) -> complex:
    """Driving-point impedance at node ``k`` of ``y`` with ``grounded_nodes`` shorted to ground.

    Only the connected component of ``k`` is solved; it returns ``inf`` when that component has
    no path to ground (no grounded node and no shunt admittance).
    """
    if grounded_nodes[k]:
        return 0.0
    n = y.shape[0]
    linked = (np.abs(y) > 0) & ~np.eye(n, dtype=bool)
    comp, stack = {k}, [k]
    while stack:
        i = stack.pop()
        for j in np.flatnonzero(linked[i]):
            if j not in comp and not grounded_nodes[j]:
                comp.add(j)
                stack.append(j)
            elif grounded_nodes[j]:
                comp.add(j)
    nodes = np.array(sorted(comp))
    free = nodes[~grounded_nodes[nodes]]
    tie = np.abs(y[np.ix_(free, free)].sum(axis=1)).max() if free.size else 0.0
    if not grounded_nodes[nodes].any() and tie < 1e-12:
        return complex(np.inf)
    sub = y[np.ix_(free, free)]
    e = np.zeros(len(free), dtype=complex)
    pos = int(np.searchsorted(free, k))
    e[pos] = 1.0
    try:
        z = np.linalg.solve(sub, e)
    except np.linalg.LinAlgError:
        return complex(np.inf)
    return complex(z[pos])


@one_thread
def sequence_impedances(system, cond, bus_i: int) -> tuple:
    """``(Z2, Z0)`` at bus index ``bus_i`` for the network condition ``cond`` (system base pu)."""
    net, case = system.net, system.case
    line_on = np.array(cond.line_on, dtype=bool)
    gen_on = np.array(cond.gen_on, dtype=bool)
    scale = np.array(cond.load_scale)
    nb = net.nb
    lines = case.records("Line", in_service=False)

    # negative sequence: positive-sequence branches with reversed phase shift
    y2 = np.zeros((nb, nb), dtype=complex)
    for k, ln in enumerate(lines):
        if not line_on[k]:
            continue
        f, t = net.line_from[k], net.line_to[k]
        y = 1.0 / complex(ln["r"], ln["x"])
        m = ln["tap"] * np.exp(-1j * ln["phi"])
        ysh = complex(ln["g"], ln["b"]) / 2
        y2[f, f] += (y + complex(ln["g1"], ln["b1"]) + ysh) / abs(m) ** 2
        y2[t, t] += y + complex(ln["g2"], ln["b2"]) + ysh
        y2[f, t] -= y / np.conj(m)
        y2[t, f] -= y / m
    y2[np.diag_indices(nb)] += net.shunt_y + system.y_load * scale
    # zero sequence
    y0 = np.zeros((nb, nb), dtype=complex)
    for k, ln in enumerate(lines):
        if not line_on[k]:
            continue
        f, t = net.line_from[k], net.line_to[k]
        is_tr = ln["trans"] == 1 or ln["tap"] != 1.0 or ln["phi"] != 0.0
        r0 = ln["r0"] if ln["r0"] >= 0 else (ln["r"] if is_tr else 3 * ln["r"])
        x0 = ln["x0"] if ln["x0"] >= 0 else (ln["x"] if is_tr else 3 * ln["x"])
        b0 = ln["b0"] if ln["b0"] >= 0 else (0.0 if is_tr else 0.6 * ln["b"])
        z0 = complex(r0, x0)
        y = 1.0 / z0 if z0 != 0 else 1e12
        cc = int(ln["CC"])
        if cc == 1:
            y0[f, f] += y + 0.5j * b0
            y0[t, t] += y + 0.5j * b0
            y0[f, t] -= y
            y0[t, f] -= y
        elif cc == 2:
            y0[f, f] += y
        elif cc == 3:
            y0[t, t] += y
    loads_grounded = np.zeros(nb, dtype=bool)
    for ld in case.records("PQ"):
        if ld["grounded"] == 1:
            loads_grounded[net.bus_index[ld["bus"]]] = True
    y0[np.diag_indices(nb)] += np.where(loads_grounded, system.y_load * scale, 0.0)

    for g in range(system.ng):
        if not gen_on[g]:
            continue
        b = system.gen_bus[g]
        x2, x0, grounded = system.seq_machine[g]
        ra = system.mach[g, L.M_RA]
        y2[b, b] += 1.0 / complex(ra, x2)
        if grounded:
            y0[b, b] += 1.0 / complex(ra, x0)
    grounded_nodes = np.zeros(nb, dtype=bool)
    grounded_nodes[system.infinite_bus] = True
    # buses outside the fault bus's live island play no part; a bolted three-phase fault
    # elsewhere is not combined with an unbalanced one here
    return _thevenin(y2, grounded_nodes, bus_i), _thevenin(y0, grounded_nodes, bus_i)


def fault_shunt(code: int, z2: complex, z0: complex, zf: complex) -> complex:
    """Positive-sequence shunt impedance of fault ``code`` (see the module docstring)."""
    if code == 0:
        return zf
    if code == 1:
        return z2 + z0 + 3 * zf
    if code == 2:
        a, b = z2, z0 + 3 * zf
        if np.isinf(b):
            return a
        return a * b / (a + b) if (a + b) != 0 else 0.0
    if code == 3:
        return z2 + zf
    raise ValueError(f"fault code {code!r}: must be 0 (3-phase), 1 (LG), 2 (LLG) or 3 (LL)")
