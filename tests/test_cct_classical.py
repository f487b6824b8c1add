"""Physics check without a reference tool: the classical WSCC 9-bus critical clearing time.

Textbook fault (Anderson and Fouad, ch. 2): three-phase fault at bus 7 at the end of line 5-7,
cleared by opening line 5-7. The reference value is derived independently here: the classical
model reduced to the machines' internal nodes (Kron reduction of the pre-fault, fault-on and
post-fault networks) integrated with SciPy's adaptive Runge-Kutta at tight tolerances, and the
clearing time bisected. That code shares nothing with dgenv's engine but the power flow,
which tests/test_powerflow.py checks against the textbook and ANDES.
"""

import numpy as np
from scipy.integrate import solve_ivp

from dgenv.metrics import critical_clearing_time
from dgenv.sim.engine import Simulator
from dgenv.sim.events import line_fault
from dgenv.sim.powerflow import solve_power_flow

T_END = 2.0  # s; the undamped classical model is multi-swing unstable near the CCT: a longer
#              window makes the verdict non-monotonic in the clearing time (seen at 3 s)


def _independent_cct(case, tol=2e-4):
    buses = [b["idx"] for b in case.records("Bus")]
    ix = {b: i for i, b in enumerate(buses)}
    n = len(buses)

    def ybus(skip_line=None):
        y = np.zeros((n, n), dtype=complex)
        for ln in case.records("Line"):
            if skip_line and {ln["bus1"], ln["bus2"]} == set(skip_line):
                continue
            a, b = ix[ln["bus1"]], ix[ln["bus2"]]
            ys = 1 / complex(ln["r"], ln["x"])
            y[a, a] += ys + 0.5j * ln["b"]
            y[b, b] += ys + 0.5j * ln["b"]
            y[a, b] -= ys
            y[b, a] -= ys
        return y

    pf = solve_power_flow(case)
    gens = case.records("GENCLS")
    gb = [ix[g["bus"]] for g in gens]
    ng = len(gens)
    e, m, pm = [], [], []
    for g in gens:
        v = pf.v[ix[g["bus"]]]
        s = pf.gen_s[g["gen"]]
        i = np.conj(s / v)
        e.append(v + 1j * g["xd1"] * case.mva / g["Sn"] * i)
        m.append(g["M"] * g["Sn"] / case.mva)
        pm.append((e[-1] * np.conj(i)).real)
    e, m, pm = np.array(e), np.array(m), np.array(pm)
    y_load = np.zeros(n, dtype=complex)
    for ld in case.records("PQ"):
        k = ix[ld["bus"]]
        y_load[k] += complex(ld["p0"], -ld["q0"]) / abs(pf.v[k]) ** 2

    def reduced(skip_line=None, shorted=None):
        yb = ybus(skip_line) + np.diag(y_load)
        yg = np.array([1 / (1j * g["xd1"] * case.mva / g["Sn"]) for g in gens])
        big = np.zeros((ng + n, ng + n), dtype=complex)
        big[:ng, :ng] = np.diag(yg)
        big[ng:, ng:] = yb
        for k, b in enumerate(gb):
            big[ng + b, ng + b] += yg[k]
            big[k, ng + b] -= yg[k]
            big[ng + b, k] -= yg[k]
        keep = [k for k in range(ng + n) if shorted is None or k != ng + ix[shorted]]
        big = big[np.ix_(keep, keep)]
        a, b = big[:ng, :ng], big[:ng, ng:]
        return a - b @ np.linalg.solve(big[ng:, ng:], b.T)

    y_fault, y_post = reduced(shorted=7), reduced(skip_line=(5, 7))
    ws = 2 * np.pi * case.freq
    emag, d0 = np.abs(e), np.angle(e)

    def rhs(yred):
        def f(_, z):
            d, w = z[:ng], z[ng:]
            ee = emag * np.exp(1j * d)
            pe = (ee * np.conj(yred @ ee)).real
            return np.concatenate([ws * w, (pm - pe) / m])
        return f

    def stable(tc):
        z0 = np.concatenate([d0, np.zeros(ng)])
        s1 = solve_ivp(rhs(y_fault), (0, tc), z0, rtol=1e-10, atol=1e-12)
        s2 = solve_ivp(rhs(y_post), (tc, T_END), s1.y[:, -1], rtol=1e-10, atol=1e-12, max_step=0.01)
        d = np.degrees(s2.y[:ng])
        return (d.max(axis=0) - d.min(axis=0)).max() < 180.0

    lo, hi = 0.05, 0.5
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def test_classical_wscc9_critical_clearing_time(cases):
    case = cases("wscc9_gencls")
    make = lambda batch: Simulator(case, batch=batch, dt=0.002, record="gens")  # noqa: E731
    net = make(1).system.net
    lo, hi = critical_clearing_time(make, lambda tc: line_fault(net, 7, 5, 0.0, tc, "trip"),
                                    t_fault=0.0, lo=0.05, hi=0.5, t_end=T_END, tol=2e-4)
    ours = 0.5 * (lo + hi)
    reference = _independent_cct(case)
    assert abs(ours - reference) < 1e-3, (ours, reference)
    # Published brackets (docs/references/wscc9_cct.md): Anderson and Fouad's example clears
    # this fault stably in 5 cycles (0.0833 s); Salam, Rashid, Rahman and Rizon (Engineering
    # Letters 22:1, EL_22_1_01; CYME, bus-7 fault) find it stable at 0.15 s, unstable at 0.2 s.
    assert 0.15 < ours < 0.20
