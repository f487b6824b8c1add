"""The all-electric ship case: droop governors hold the island's frequency; fault outcomes."""

import numpy as np
import pytest

from dgenv.metrics import verdict
from dgenv.sim.engine import Simulator
from dgenv.sim.events import LoadStep, line_fault
from dgenv.sim.models import rowen


def test_droop_governors_settle_the_frequency_after_a_load_step(cases):
    case = cases("aens")
    sim = Simulator(case, record="gens", record_every=10)
    sys_ = sim.system
    sim.add_events([LoadStep(0.5, 1.5, bus=2), LoadStep(0.5, 1.5, bus=12)])   # +10 kW in all
    tr = sim.run(30.0)
    assert sim.status[0] == 0
    w = tr.omega[0, -1, :2]
    assert np.abs(tr.omega[0, -50:, :2] - w).max() < 1e-5                      # settled
    # static characteristic of governor + Rowen turbine, per unit speed drop d (turbine pu):
    # dTm/dd = bf2*K3*W - bf2*(K6 + K3*Fd0) + cf2 (the droop, the fuel pump's speed factor and
    # f2's speed term); both 59 kW turbines share the load step
    fd0 = sim.gov[0, 0, rowen.C_FD0]
    stiff = 1.3 * 0.77 * 10.0 - 1.3 * (0.23 + 0.77 * fd0) + 0.5
    dp_mw = float(np.sum(tr.pe[0, -1, :2] - sys_.pe0[:2])) * case.mva
    expected = dp_mw / (2 * 0.059 * stiff)
    assert 1 - w[0] == pytest.approx(expected, rel=0.03)
    assert dp_mw > 0.008          # the generators took the step (less what the slower motors shed)


def test_a_100_ms_switchboard_fault_is_beyond_the_ships_critical_clearing_time(cases):
    """Table F.2's H = 0.1 s: a bolted 100 ms fault at the main switchboard unloads both
    generators, which gain ~0.3 pu of speed in it (Pm / 2H = 2.5 pu/s) and, with the stalling
    motors holding the voltage down after clearing, run away."""
    sim = Simulator(cases("aens"), batch=2)
    net = sim.system.net
    sim.add_events(line_fault(net, 1, 2, 0.1, 0.2, "keep"), scenarios=[0])
    sim.add_events(line_fault(net, 1, 2, 0.1, 0.12, "keep"), scenarios=[1])
    tr = sim.run(3.0)
    assert sim.status_text(0).startswith("stopped: rotor speed")     # flagged, not crashed
    assert np.all(np.isfinite(tr.omega[1])) and np.all(np.isfinite(tr.omega[0, tr.t < sim.t_stop[0]]))
    assert verdict(sim, tr, 0)["verdict"] != "stable" and np.nanmax(tr.omega[0, :, :2]) > 1.3
    assert np.nanmax(tr.omega[1, :, :2]) < 1.1
    assert verdict(sim, tr, 1)["verdict"] == "stable"                          # 20 ms rides through


def test_the_kept_zip_inverse_gives_the_fresh_newton_solution(cases):
    """Mid-transient (a fault at the motor bus just cleared), the chord iterations on the
    inverse Jacobian kept from earlier stages land on the network solution that Newton's method
    finds from zero load currents with a fresh Jacobian: same derivatives to 1e-9 (relative)."""
    sim = Simulator(cases("aens"), record="gens", parallel=False)
    K = sim._kernel
    sim.add_events(line_fault(sim.system.net, 3, 4, 0.1, 0.13, "keep"))
    for _ in range(8):
        sim.advance(0.02)                                             # to t = 0.16 s, 30 ms after clearing
    iinj, v, nw = (w[0].copy() for w in sim._work[:3])
    assert nw[-1, 0] == 1.0                                           # an inverse is kept
    zp, vcp, _, _, gonp, zsp = sim._stack()[:6]
    c, sys_ = sim._cur[0], sim.system
    x = sim.x[0]
    args = (x, sim.mach[0], sim.exc[0], sim.pss[0], sim.gov[0], zp[c], vcp[c], gonp[c], sys_.zip_si, sys_.zip_sp,
            zsp[c], sys_.zip_vmin)
    dx_chord = np.zeros_like(x)
    K._evaluate(*args, dx_chord, iinj, v, nw, np.zeros((sys_.ng, K.OUT_COLUMNS)))
    dx_fresh = sim.derivatives(0)                                     # fresh scratch: Newton from zero currents
    assert np.abs(dx_fresh).max() > 1e-2                              # far from equilibrium
    scale = np.maximum(np.abs(dx_fresh), 1.0)
    assert np.max(np.abs(dx_chord - dx_fresh) / scale) < 1e-9
    iinj, v, nw = (w[0].copy() for w in sim._work[:3])
    iinj[sys_.ng:sys_.ng + sys_.zip_si.shape[0]] *= 1.3                # a start 30 % off: chord, then Newton
    dx_far = np.zeros_like(x)
    K._evaluate(*args, dx_far, iinj, v, nw, np.zeros((sys_.ng, K.OUT_COLUMNS)))
    assert np.max(np.abs(dx_far - dx_fresh) / scale) < 1e-9
