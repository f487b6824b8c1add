"""TGOV1 (``dgenv/sim/models/tgov1.py``): rest, droop, valve limits, linearisation, export and
ANDES.

The ANDES comparison uses the tolerances of ``tests/test_validation_andes.py`` (rotor angles
within 1 degree over 5 s, speeds within 1e-4 pu, bus voltages within 0.01 pu; both tools at a
2 ms step, fault reactance 1e-4 pu).
"""

import numpy as np
import pytest

from dgenv.cases import load_case
from dgenv.sim import layout as L
from dgenv.sim.engine import Simulator
from dgenv.sim.events import LoadStep, line_fault
from dgenv.sim.models import tgov1

GENS = ("G1", "G2", "G3")
TN = 250.0          # MW, each turbine's rating


def _case(**fields):
    """WSCC 9-bus with a TGOV1 on every machine (``fields`` override the ANDES defaults;
    a dict value gives a per-machine value)."""
    data = load_case("wscc9").to_dict()
    recs = []
    for g in GENS:
        rec = {"idx": f"TG_{g}", "syn": g, "Tn": TN}
        rec.update({k: (v[g] if isinstance(v, dict) else v) for k, v in fields.items()})
        recs.append(rec)
    data["TGOV1"] = recs
    return load_case(data)


def _tm0_on_tn() -> dict:
    """Each machine's initial mechanical power, pu of the turbine rating."""
    base = load_case("wscc9")
    sys_ = Simulator(base, record="none").system
    return {g: sys_.gov[i, L.G_TM0] * base.mva / TN for i, g in enumerate(sys_.gen_ids)}


def test_rest_without_disturbance():
    sim = Simulator(_case(), record="gens")
    assert np.abs(sim.derivatives(0)).max() < 1e-10
    sim.run(5.0)
    assert np.abs(sim.x[0] - sim.system.x0).max() < 1e-12
    g = sim.system.slot_of[("TGOV1", "TG_G1")]
    assert sim.x[0, g, L.X_GOV] == pytest.approx(_tm0_on_tn()["G1"], abs=1e-12)


def test_droop_sets_the_steady_state_power_sharing():
    """After a 5 % load step the units settle at one frequency, each taking up
    ``-(omega - 1) / R`` of its rating (the machines have no damping or armature resistance)."""
    r = {"G1": 0.05, "G2": 0.04, "G3": 0.08}
    sim = Simulator(_case(R=r, T1=0.1, T2=0.5, T3=2.0), record="gens")
    sim.add_events([LoadStep(1.0, 1.05)])
    tr = sim.run(40.0)
    w = tr.omega[0, -1]
    assert np.ptp(w) < 1e-9 and w[0] < 1.0 - 5e-4
    taken = tr.pe[0, -1] - sim.system.pe0
    droop = np.array([-(w[i] - 1.0) / r[g] * TN / 100.0 for i, g in enumerate(GENS)])
    assert np.abs(taken - droop).max() < 1e-6
    assert np.abs(tr.omega[0, -1] - tr.omega[0, -50]).max() < 1e-9


def test_valve_limit_holds_and_releases():
    """A trip that speeds the machines up closes the valves onto VMIN; the clamped state never
    passes it and leaves it again (anti-windup: no integration beyond the limit)."""
    tm0 = _tm0_on_tn()
    vmin = {g: round(tm0[g] - 0.05, 4) for g in GENS}
    case = _case(VMIN=vmin, VMAX=1.2, T1=0.5, T2=1.0, T3=5.0, Dt=0.1)
    sim = Simulator(case, record="gens")
    sim.add_events(line_fault(sim.system.net, 7, 5, 1.0, 1.05, "trip", x=1e-4))
    slots = [sim.system.slot_of[("TGOV1", f"TG_{g}")] for g in GENS]
    low = np.array([vmin[g] for g in GENS])
    lag = []
    for _ in range(80):
        sim.advance(0.1)
        lag.append(sim.x[0, slots, L.X_GOV].copy())
    lag = np.array(lag)
    assert (lag >= low - 1e-15).all()
    held = np.abs(lag - low) < 1e-12
    assert held.any(axis=0).sum() >= 2                       # the limit binds on two units or more
    for k in np.flatnonzero(held.any(axis=0)):
        assert not held[-1, k]                               # and each leaves it again


def test_linearisation_has_the_valve_and_reheater_states():
    from dgenv.smallsignal import linearise

    res = linearise(_case(T1=0.1, T2=0.2, T3=10.0))
    for g in GENS:
        assert f"TGOV1 TG_{g} lag" in res.states and f"TGOV1 TG_{g} ll" in res.states
    i = res.states.index("TGOV1 TG_G1 ll")
    j = res.states.index("TGOV1 TG_G1 lag")
    assert res.A[i, i] == pytest.approx(-1.0 / 10.0, rel=1e-6)     # T3*LL' = LAG - LL
    assert res.A[i, j] == pytest.approx(1.0 / 10.0, rel=1e-6)


def test_export_names_the_andes_model():
    from dgenv.cases.andes_export import to_andes

    exported, warnings = to_andes(_case(T3=4.0).to_dict())
    recs = exported["TGOV1"]
    assert [r["syn"] for r in recs] == list(GENS)
    assert recs[0]["T3"] == 4.0 and recs[0]["Tn"] == TN
    assert not [w for w in warnings if "TGOV1" in w]


def test_bad_records_are_refused_with_their_field():
    with pytest.raises(ValueError, match="VMIN must be < VMAX"):
        _case(VMIN=1.0, VMAX=0.5)
    with pytest.raises(ValueError, match="T3"):
        _case(T3=0.0)
    with pytest.raises(ValueError, match="TGOV1 TG_G2: initial power"):
        Simulator(_case(VMAX={"G1": 1.2, "G2": 0.3, "G3": 1.2}), record="none")


def test_settable_fields_reach_the_row():
    sim = Simulator(_case(), batch=2, record="none")
    sim.set_param("TGOV1", "TG_G3", "T3", 7.5, scenarios=[1])
    g = sim.system.slot_of[("TGOV1", "TG_G3")]
    assert sim.gov[1, g, tgov1.C_T3] == 7.5 and sim.gov[0, g, tgov1.C_T3] == 10.0


@pytest.mark.slow
@pytest.mark.parametrize("fields", [
    {},                                                     # ANDES's defaults
    {"T1": 0.5, "T2": 1.0, "T3": 5.0, "Dt": 0.1, "limits": True},   # the valves reach VMIN
], ids=["defaults", "limits"])
def test_matches_andes(fields):
    pytest.importorskip("andes", reason="ANDES is not installed: pip install 'dgenv[test]' to run the validation")
    from dgenv.validation.compare import compare

    fields = dict(fields)
    if fields.pop("limits", False):
        tm0 = _tm0_on_tn()
        fields["VMIN"] = {g: round(tm0[g] - 0.05, 4) for g in GENS}
    case = _case(**fields)
    net = Simulator(case, record="none").system.net
    res = compare(case, line_fault(net, 7, 5, 1.0, 1.05, "trip", x=1e-4), t_end=5.0)
    assert not res["andes"]["suspect"], res["andes"]["warnings"]
    err = res["errors"]
    assert res["angle_swing_deg"] > 2.0
    assert err["angle_deg"] < 1.0 and err["speed_pu"] < 1e-4 and err["vbus_pu"] < 0.01, err
    plain = compare(load_case("wscc9"), line_fault(net, 7, 5, 1.0, 1.05, "trip", x=1e-4), t_end=5.0,
                    andes_result=res["andes"])
    assert plain["errors"]["speed_pu"] > 1e-3                 # the governors act
