"""Newton-Raphson power flow in polar coordinates (used to initialise the dynamics).

Standard formulation (Tinney and Hart, "Power flow solution by Newton's method", IEEE Trans.
PAS-86, 1967; derivative formulas as MATPOWER's ``dSbus_dV``): unknowns are the angles of all
non-slack buses and the magnitudes of PQ buses; loads (``PQ``) are constant power; ``PV`` and
``Slack`` hold their voltage magnitude; reactive limits are not enforced (as ANDES's default).
The iteration stops when the largest power mismatch is below ``tol`` (pu).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .blas import one_thread
from .network import Network


class PowerFlowError(RuntimeError):
    """The power flow did not converge."""


@dataclass
class PowerFlowResult:
    """Solved bus voltages and generator outputs (system base, per unit)."""

    v: np.ndarray            # complex bus voltages, network order
    iterations: int
    mismatch: float          # largest |P| or |Q| mismatch at the solution
    gen_s: dict              # static generator idx -> complex power injected
    bus_ids: list

    def vm(self, bus):
        return abs(self.v[self.bus_ids.index(bus)])

    def va(self, bus):
        return float(np.angle(self.v[self.bus_ids.index(bus)]))


@one_thread
def solve_power_flow(case, net: Network | None = None, tol: float = 1e-10, max_iter: int = 30) -> PowerFlowResult:
    """Solve the power flow of ``case``; raise :class:`PowerFlowError` if it diverges, and a
    ValueError naming the buses that no in-service line connects to the slack bus."""
    net = net or Network(case)
    nb = net.nb
    (slack,) = case.records("Slack")
    labels = net.components(net.line_in_service)
    cut = [str(b) for b, lab in zip(net.bus_ids, labels) if lab != labels[net.bus_index[slack["bus"]]]]
    if cut:
        shown = ", ".join(cut[:10]) + (f" and {len(cut) - 10} more" if len(cut) > 10 else "")
        raise ValueError(f"{case.name}: bus{'es' if len(cut) > 1 else ''} {shown} not connected to the slack bus "
                         f"{slack['bus']} by any in-service line: the power flow has no solution there "
                         f"(connect or remove {'them' if len(cut) > 1 else 'it'})")
    ybus = net.ybus()
    kind = np.zeros(nb, dtype=int)          # 0 PQ, 1 PV, 2 slack
    p_gen = np.zeros(nb)
    v = net.v_guess.copy()
    i_slack = net.bus_index[slack["bus"]]
    kind[i_slack] = 2
    v[i_slack] = slack["v0"] * np.exp(1j * slack["a0"])
    for pv in case.records("PV"):
        i = net.bus_index[pv["bus"]]
        kind[i] = 1
        p_gen[i] += pv["p0"]
        v[i] = pv["v0"] * np.exp(1j * np.angle(v[i]))
    p_spec = p_gen - net.load_s.real
    q_spec = -net.load_s.imag
    ang_idx = np.flatnonzero(kind != 2)
    mag_idx = np.flatnonzero(kind == 0)
    na = len(ang_idx)

    for it in range(max_iter + 1):
        s = v * np.conj(ybus @ v)
        f = np.concatenate([s.real[ang_idx] - p_spec[ang_idx], s.imag[mag_idx] - q_spec[mag_idx]])
        err = float(np.max(np.abs(f))) if f.size else 0.0
        if err < tol:
            break
        if it == max_iter or not np.isfinite(err):
            raise PowerFlowError(f"{case.name}: power flow did not converge in {max_iter} iterations "
                                 f"(largest mismatch {err:.3e} pu)")
        ibus = ybus @ v
        vn = v / np.abs(v)
        ds_dva = 1j * np.diag(v) @ np.conj(np.diag(ibus) - ybus @ np.diag(v))
        ds_dvm = np.diag(v) @ np.conj(ybus @ np.diag(vn)) + np.diag(vn) @ np.conj(np.diag(ibus))
        jac = np.block([
            [ds_dva.real[np.ix_(ang_idx, ang_idx)], ds_dvm.real[np.ix_(ang_idx, mag_idx)]],
            [ds_dva.imag[np.ix_(mag_idx, ang_idx)], ds_dvm.imag[np.ix_(mag_idx, mag_idx)]],
        ])
        dx = np.linalg.solve(jac, -f)
        va = np.angle(v)
        vm = np.abs(v)
        va[ang_idx] += dx[:na]
        vm[mag_idx] += dx[na:]
        v = vm * np.exp(1j * va)

    s_inj = v * np.conj(ybus @ v)
    gen_s = {}
    for m in ("PV", "Slack"):
        for g in case.records(m):
            i = net.bus_index[g["bus"]]
            gen_s[g["idx"]] = complex(s_inj[i] + net.load_s[i])
    return PowerFlowResult(v=v, iterations=it, mismatch=err, gen_s=gen_s, bus_ids=list(net.bus_ids))
