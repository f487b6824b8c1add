"""Solid oxide fuel cell with its PCU (ieee37_mt_sofc): stack physics, controls, faults."""

import math

import numpy as np
import pytest

from dgenv.sim.engine import Simulator
from dgenv.sim.events import Fault, GenSwitch
from dgenv.sim.models import sofc
from dgenv.sim.models.sofc import F_KMOL, R_KMOL


def _sim(cases, **kw):
    sim = Simulator(cases("ieee37_mt_sofc"), **kw)
    return sim, sim.system.gen_slot["FC1"]


def test_steady_stack_is_the_nernst_operating_point(cases):
    sim, g = _sim(cases)
    x, mp = sim.x[0, g], sim.mach[0, g]
    kr = mp[sofc.C_N0] / (4 * F_KMOL)
    i = x[sofc.X_I]
    assert x[sofc.X_QH2] / (2 * kr * i) == pytest.approx(1 / mp[sofc.C_UOPT], rel=1e-12)   # utilisation
    vfc = mp[sofc.C_N0] * (mp[sofc.C_E0] + R_KMOL * mp[sofc.C_T] / (2 * F_KMOL) * math.log(
        x[sofc.X_PH2] * math.sqrt(x[sofc.X_PO2]) / x[sofc.X_PH2O])) - mp[sofc.C_R] * i
    assert vfc * i == pytest.approx(sim.system.pe0[g] * mp[sofc.C_PBASE], rel=1e-9)      # 100 kW
    assert 250 < vfc < 400 and 250 < i < 400


def test_power_set_point_is_followed_within_the_utilisation_limits(cases):
    sim, g = _sim(cases, record="gens", record_every=4)
    p0 = sim.system.pe0[g]
    kr = sim.mach[0, g, sofc.C_KR]
    umin, umax = sim.mach[0, g, sofc.C_UMIN], sim.mach[0, g, sofc.C_UMAX]

    def run(seconds):
        util = []
        for _ in range(int(round(seconds / 0.1))):
            sim.advance(0.1)
            util.append(2 * kr * sim.x[0, g, sofc.X_I] / sim.x[0, g, sofc.X_QH2])
        return np.array(util)

    sim.set_param("SOFC", "FC1", "pref", 0.3 * p0)
    down = run(60.0)
    assert sim.trajectory().pe[0, -1, g] == pytest.approx(0.3 * p0, rel=1e-3)
    sim.set_param("SOFC", "FC1", "pref", p0)
    up = run(60.0)
    assert sim.trajectory().pe[0, -1, g] == pytest.approx(p0, rel=1e-3)
    util = np.concatenate([down, up])
    # the limits act on the current reference; the stack current follows it with Te, so the
    # utilisation never exceeds Umax (no fuel starvation) while it may dip below Umin for a
    # while after a decrease (excess fuel, harmless)
    assert util.max() <= umax + 1e-9 and util.min() < umin
    # on the way up the reference is held at the maximum utilisation: the power follows the
    # set point only as fast as the fuel processor (Tf = 5 s) delivers hydrogen
    assert up.max() > 0.5 * (umax + sim.mach[0, g, sofc.C_UOPT])
    pe = sim.trajectory().pe[0, :, g]
    t = sim.trajectory().t
    assert pe[np.searchsorted(t, 62.0)] < 0.6 * p0 and pe[np.searchsorted(t, 80.0)] > 0.98 * p0


def test_fault_disconnection_and_reconnection(cases):
    sim, g = _sim(cases, batch=2, record="gens")
    sim.add_events([Fault(13, 0.5, 0.6)], scenarios=[0, 1])
    sim.add_events([GenSwitch("FC1", 0.5, online=False), GenSwitch("FC1", 1.5, online=True)], scenarios=[1])
    tr = sim.run(6.0)
    assert sim.status.tolist() == [0, 0]
    assert np.all(np.isfinite(tr.pe))
    off = (tr.t > 0.51) & (tr.t < 1.49)
    assert np.all(tr.pe[1, off, g] == 0.0)
    assert abs(tr.pe[0, -1, g] - sim.system.pe0[g]) < 0.02 * sim.system.pe0[g]
    assert abs(tr.pe[1, -1, g] - sim.system.pe0[g]) < 0.05 * sim.system.pe0[g]
