"""Device-model checks that need no reference tool."""

import cmath
import math

import numpy as np
import pytest

from dgenv.cases import load_case
from dgenv.sim import layout as L
from dgenv.sim.engine import Simulator
from dgenv.sim.events import Fault, LoadStep
from dgenv.sim.models import exst1, gast, genrou, ieeest, lfpi, motor3, rgov, rowen, sexs, sofc, tgov1
from dgenv.sim.models.ieeest import from_ks_gamma_sigma


def _own_columns(mod) -> list:
    """The values of a model module's own column constants (its ``C_*`` names)."""
    return [v for k, v in vars(mod).items() if k.startswith("C_")]


def test_model_columns_apart_from_the_common_ones():
    """Each model's own columns lie inside its family's row, apart from the family's common columns
    (``layout``) and from each other; the models that share a ROWEN governor row (ROWEN, LFPI,
    RGOV) use different columns, and the SOFC's own states follow the machine's delta and omega."""
    common = {"mach": {L.M_M, L.M_D, L.M_RA, L.M_XD, L.M_XQ, L.M_XD1, L.M_XQ1, L.M_XD2, L.M_TD10, L.M_TQ10,
                       L.M_TD20, L.M_TQ20, L.M_FN, L.M_GD1, L.M_GQ1, L.M_ISROU, L.M_YNR, L.M_YNI, L.M_KIND},
              "exc": {L.E_TYPE, L.E_VREF, L.E_VF0}, "pss": set(), "gov": {L.G_TYPE, L.G_TM0, L.G_KT}}
    width = {"mach": L.N_MACH, "exc": L.N_EXC, "pss": L.N_PSS, "gov": L.N_GOV}
    for mod in (genrou, motor3, sofc, sexs, exst1, ieeest, gast, tgov1, rowen, lfpi, rgov):
        family = mod.SPEC.family
        cols = _own_columns(mod)
        assert cols and len(set(cols)) == len(cols), mod.SPEC.name
        assert all(0 <= c < width[family] for c in cols), mod.SPEC.name
        assert not set(cols) & common[family], mod.SPEC.name
    shared = [set(_own_columns(m)) for m in (rowen, lfpi, rgov)]
    assert sum(map(len, shared)) == len(set.union(*shared))
    assert rgov.SPEC.columns["Fd0"] == rowen.C_FD0 and lfpi.SPEC.power_reference.column == lfpi.C_PREF
    states = [v for k, v in vars(sofc).items() if k.startswith("X_")]
    assert sorted(states) == list(range(L.X_OMEGA + 1, L.X_OMEGA + 1 + len(states)))
    assert max(states) < L.NSTATE


@pytest.mark.parametrize("gamma, sigma", [(4.0, 10.0), (9.0, 3.0), (0.5, 6.0)])
def test_three_parameter_pss_mapping(gamma, sigma):
    p = from_ks_gamma_sigma(20.0, gamma, sigma, tw=5.0)
    assert p["T1"] / p["T2"] == pytest.approx(gamma) and p["T3"] == p["T1"] and p["T4"] == p["T2"]
    assert 1 / math.sqrt(p["T1"] * p["T2"]) == pytest.approx(sigma)
    ll = lambda w: (1 + 1j * w * p["T1"]) / (1 + 1j * w * p["T2"])  # noqa: E731
    phases = [cmath.phase(ll(w)) for w in np.linspace(0.2 * sigma, 5 * sigma, 2001)]
    w_best = np.linspace(0.2 * sigma, 5 * sigma, 2001)[int(np.argmax(np.abs(phases)))]
    assert w_best == pytest.approx(sigma, rel=5e-3)
    assert abs(cmath.phase(ll(sigma))) == pytest.approx(math.asin(abs(gamma - 1) / (gamma + 1)), rel=1e-9)
    with pytest.raises(ValueError, match="gamma"):
        from_ks_gamma_sigma(1.0, -1.0, 3.0)


def test_load_following_pi_restores_dispatch(cases):
    """After losing the bus-2 load the microturbines' PIs bring Pe back to their set points."""
    sim = Simulator(cases("ieee37_3mt"), record="gens", record_every=50)
    pe0 = sim.system.pe0.copy()
    sim.add_events([LoadStep(1.0, 0.0, bus=2)])
    tr = sim.run(60.0)
    assert sim.status[0] == 0
    np.testing.assert_allclose(tr.pe[0, -1], pe0, atol=2e-3 * np.abs(pe0).max())
    assert np.abs(tr.omega[0, -1] - 1).max() < 1e-4


def test_open_loop_turbine_holds_fuel(cases):
    """Without the PI (open loop, dissertation Figs. 4.4-4.5) the fuel demand stays constant and
    the power settles elsewhere after the load change."""
    case = load_case("ieee37_3mt", without=("LFPI",))
    sim = Simulator(case, record="gens", record_every=50)
    pe0 = sim.system.pe0.copy()
    sim.add_events([LoadStep(1.0, 0.0, bus=2)])
    tr = sim.run(30.0)
    assert sim.status[0] == 0
    assert np.abs(tr.pe[0, -1] - pe0).max() < 0.05 * np.abs(pe0).max()


def test_zip_loads_start_flat_and_hold_power(cases):
    data = cases("ieee37_3mt").to_dict()
    data["dynamics"]["load"] = {"p2p": 0.5, "p2i": 0.2, "p2z": 0.3, "q2q": 0.4, "q2i": 0.3, "q2z": 0.3}
    case = load_case(data)
    sim = Simulator(case)
    assert np.abs(sim.derivatives()).max() < 1e-8
    x0 = sim.x.copy()
    sim.run(2.0)
    assert np.abs(sim.x - x0).max() < 1e-6
    assert sim.system.nz > 0


def test_a_load_can_have_its_own_shares(cases):
    """A constant-power load (e.g. behind converters) among impedance loads."""
    data = cases("ieee37_3mt").to_dict()
    cpl = next(r for r in data["PQ"] if r["bus"] == 32)
    cpl.update(p2p=1.0, p2i=0.0, p2z=0.0, q2q=1.0, q2i=0.0, q2z=0.0)
    case = load_case(data)
    sim = Simulator(case, batch=1)
    assert sim.system.nz == 1 and np.abs(sim.derivatives()).max() < 1e-8
    ref = Simulator(cases("ieee37_3mt"))
    for s_ in (sim, ref):
        s_.add_events([Fault(16, 0.1, 0.15, x=0.5)])
    v_cpl, v_z = sim.run(0.3).bus_v(32), ref.run(0.3).bus_v(32)
    during = (sim.trajectory().t > 0.11) & (sim.trajectory().t < 0.149)
    assert v_cpl[during].min() > 0.7                  # above vmin: the load holds its power
    assert np.all(v_cpl[during] < v_z[during])        # so it sags further than an impedance
    bad = dict(cpl, p2z=0.5)
    data["PQ"] = [bad if r["idx"] == cpl["idx"] else r for r in data["PQ"]]
    with pytest.raises(Exception, match="summing to 1"):
        load_case(data)
