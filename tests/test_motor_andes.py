"""Motor3 (dgenv/sim/models/motor3.py) against ANDES 2.0.0's Motor3 (docs/validation_motor.md).

Both tools run the same exported case (``dgenv.cases.andes_export``: ANDES's Motor3 with load-
torque coefficients that reproduce our scaled torque exactly, plus a Shunt for the replaced
load's reactive-power remainder) and the same fault; the motor's slip, P, Q (consumed, system
base), its transient EMF and the bus voltages are compared at our 10 ms samples, leaving out
+-4 ms around each event. ANDES runs its implicit trapezoid with a 2 ms step, dgenv RK4 with a
2 ms step. ``switch_eps=1e-7`` makes ANDES's post-event step 1e-7 s instead of 1e-4 s: its
first step after a switch uses the pre-event derivatives (see ``dgenv.validation.andes_run``),
which alone costs ~1e-3 pu in the motor's EMF, P and Q at a fault.
"""

import numpy as np
import pytest

andes = pytest.importorskip("andes", reason="ANDES is not installed: pip install 'dgenv[test]' to run the validation")

from dgenv.cases import load_case  # noqa: E402
from dgenv.cases.andes_export import export_maps, to_andes  # noqa: E402
from dgenv.sim import layout as L  # noqa: E402
from dgenv.sim.engine import Simulator  # noqa: E402
from dgenv.sim.events import Fault  # noqa: E402
from dgenv.sim.models import motor3  # noqa: E402
from dgenv.validation.andes_run import run_andes, run_andes_pflow  # noqa: E402
from dgenv.validation.compare import compare  # noqa: E402

Z_LOAD = {"p2p": 0.0, "p2i": 0.0, "p2z": 1.0, "q2q": 0.0, "q2i": 0.0, "q2z": 1.0}
SMIB_MOTOR = dict(idx="IM2", bus=2, pq="PQ2", Sn=80.0, Vn=20.0, rs=0.01, xs=0.1, rr1=0.02, xr1=0.1,
                  xm=3.0, Hm=1.0, c1=0.1, c2=0.3, c3=0.6)       # c2 != c3: ANDES's c2/c3 quirk
WSCC_MOTOR = {"idx": "IM5", "bus": 5, "pq": "PQ5", "Sn": 160.0, "Vn": 230.0, "rs": 0.01, "xs": 0.1,
              "rr1": 0.02, "xr1": 0.1, "xm": 3.0, "Hm": 1.5, "c1": 0.0, "c2": 0.0, "c3": 1.0}
DT = 0.002
SAMPLE = 0.01


def smib_motor():
    """Infinite bus 1 - bus 4 (PQ load) - motor bus 2; a classical machine on bus 3, fed from the
    infinite bus (dgenv needs one synchronous machine; it does not swing here)."""
    return load_case({
        "format": "dgenv-case", "schema_version": 1, "name": "motor_smib",
        "system": {"mva": 100.0, "freq": 60.0}, "dynamics": {"load": dict(Z_LOAD)},
        "Bus": [{"idx": i, "name": f"Bus {i}", "Vn": 20.0} for i in (1, 2, 3, 4)],
        "Line": [{"idx": "L1-4", "bus1": 1, "bus2": 4, "r": 0.005, "x": 0.05},
                 {"idx": "L4-2", "bus1": 4, "bus2": 2, "r": 0.005, "x": 0.05},
                 {"idx": "L1-3", "bus1": 1, "bus2": 3, "r": 0.0, "x": 0.1}],
        "PQ": [{"idx": "PQ2", "bus": 2, "p0": 0.6, "q0": 0.25}, {"idx": "PQ4", "bus": 4, "p0": 0.2, "q0": 0.05}],
        "Slack": [{"idx": "SL1", "bus": 1, "v0": 1.0, "a0": 0.0}],
        "PV": [{"idx": "PV3", "bus": 3, "p0": 0.3, "v0": 1.0}],
        "GENCLS": [{"idx": "G3", "bus": 3, "gen": "PV3", "Sn": 100.0, "Vn": 20.0, "fn": 60.0, "M": 20.0,
                    "D": 0.0, "ra": 0.0, "xd1": 0.2}],
        "Motor3": [dict(SMIB_MOTOR)],
    })


def wscc9_motor():
    data = load_case("wscc9").to_dict()
    data["Motor3"] = [dict(WSCC_MOTOR)]
    return load_case(data)


def _ours(case, motor, fault, t_end, dt=DT):
    """dgenv run sampled every 10 ms: slip, P, Q, e1d, e1q of ``motor`` and its bus voltage."""
    sim = Simulator(case, dt=dt, record="all")
    sim.add_events([fault])
    g = sim.system.gen_slot[motor]
    ib = sim.system.net.bus_index[case.find("Motor3", motor)["bus"]]
    rs, x1 = sim.system.mach[g, L.M_RA], sim.system.mach[g, L.M_XD2]
    ts, st = [0.0], [sim.x[0, g, [L.X_E1D, L.X_E1Q, L.X_OMEGA]].copy()]
    for k in range(1, int(round(t_end / SAMPLE)) + 1):
        sim.run(k * SAMPLE)
        ts.append(sim.t)
        st.append(sim.x[0, g, [L.X_E1D, L.X_E1Q, L.X_OMEGA]].copy())
    tr = sim.trajectory()
    ts, st = np.array(ts), np.array(st)
    rows = [int(np.argmin(np.abs(tr.t - t))) for t in ts]
    v = tr.vphasor[0, rows, ib]
    vdq = 1j * v                                   # the motor frame: vd + j vq = j V
    e1d, e1q = st[:, 0], st[:, 1]
    # vd = e1d + rs Id - x1 Iq, vq = e1q + rs Iq + x1 Id
    det = rs * rs + x1 * x1
    a, b = vdq.real - e1d, vdq.imag - e1q
    id_, iq = (rs * a + x1 * b) / det, (rs * b - x1 * a) / det
    p = vdq.real * id_ + vdq.imag * iq
    assert np.allclose(p[1:], -np.interp(ts[1:], tr.t, tr.pe[0, :, g]), atol=1e-12)
    return {"t": ts, "slip": 1.0 - st[:, 2], "p": p, "q": vdq.imag * id_ - vdq.real * iq,
            "e1d": e1d, "e1q": e1q, "v": np.abs(v), "status": int(sim.status[0])}


def _errors(case, motor, bus, x, t_on, t_off, t_end, dt=DT, **kw):
    ours = _ours(case, motor, Fault(bus, t_on, t_off, x=x), t_end, dt)
    ref = run_andes(case.to_dict(), [{"kind": "fault", "bus": bus, "t_on": t_on, "t_off": t_off, "x": x}],
                    t_end, dt, **kw)
    assert not ref["suspect"], ref["warnings"]
    assert ref["n_not_converged"] == 0 and ours["status"] == 0
    t = ours["t"]
    keep = (np.abs(t - t_on) > 0.0041) & (np.abs(t - t_off) > 0.0041)
    mbus = case.find("Motor3", motor)["bus"]
    pairs = {"slip": f"{motor}.slip", "p": f"{motor}.p_pu", "q": f"{motor}.q_pu", "e1d": f"{motor}.e1d",
             "e1q": f"{motor}.e1q", "v": f"bus{mbus}.v_pu"}
    err = {k: float(np.abs(ours[k] - np.interp(t, ref["t"], ref[a]))[keep].max()) for k, a in pairs.items()}
    swing = float(np.ptp(ours["slip"]))
    return err, swing, ref


def test_export_reproduces_the_scaled_load_torque_and_the_operating_point():
    case = smib_motor()
    out, warnings = to_andes(case)
    assert "PQ2" not in {r["idx"] for r in out["PQ"]}
    assert any("PQ 'PQ2': replaced by Motor3 'IM2'" in w for w in warnings)
    (m,) = out["Motor3"]
    assert m["Vn"] == 20.0 and m["Sn"] == 80.0 and m["rs"] == 0.01       # motor base, as ours
    sim = Simulator(case, record="none")
    row = sim.system.mach[sim.system.gen_slot["IM2"]]
    s = np.linspace(0.0, 1.0, 11)
    ours = row[motor3.C_TLA] + row[motor3.C_TLB] * s + row[motor3.C_TLC] * s * s
    andes_tm = (m["c1"] + m["c2"] + m["c3"]) - (m["c2"] + 2 * m["c3"]) * s + m["c2"] * s * s
    assert np.allclose(andes_tm, ours, rtol=0, atol=1e-12)
    info = export_maps(case)["motors"]["IM2"]
    assert info["init"]["slip"] == pytest.approx(1 - sim.x[0, sim.system.gen_slot["IM2"], L.X_OMEGA], abs=1e-14)
    (sh,) = [r for r in out["Shunt"] if r["idx"] == "IM2:q"]
    v = abs(sim.system.pf.v[sim.system.net.bus_index[2]])
    assert -sh["b"] * v * v + info["init"]["q"] == pytest.approx(0.25, abs=1e-12)   # Q of the load kept


@pytest.mark.parametrize("make", [smib_motor, wscc9_motor])
def test_andes_power_flow_finds_the_same_motor_operating_point(make):
    """From dgenv's motor steady state ANDES's (KLU) power flow converges to the same bus
    voltages: the motor draws exactly the load it replaces."""
    from dgenv.sim.powerflow import solve_power_flow

    case = make()
    ref = run_andes_pflow(case)
    pf = solve_power_flow(case)
    for bus in pf.bus_ids:
        assert abs(pf.vm(bus) - ref["v"][bus]) < 1e-6, bus
        assert abs(pf.va(bus) - ref["a"][bus]) < 1e-6, bus
    assert ref["iterations"] <= 3


# (fault bus, reactance, duration): a bolted fault one line away, a bolted fault at the motor
# terminals, and a voltage dip to ~0.32 pu at the motor bus
SMIB_FAULTS = [(4, 1e-4, 0.1), (2, 1e-4, 0.1), (2, 0.05, 0.2)]


@pytest.mark.parametrize("bus, x, dur", SMIB_FAULTS)
def test_motor_fault_response_matches_andes(bus, x, dur):
    err, swing, _ = _errors(smib_motor(), "IM2", bus, x, 1.0, 1.0 + dur, 1.6, switch_eps=1e-7)
    assert swing > 0.04                        # the motor really slowed down (slip 0.018 -> 0.06+)
    assert err["slip"] < 2e-5, err
    assert err["p"] < 1e-3 and err["q"] < 1e-3, err
    assert err["e1d"] < 5e-4 and err["e1q"] < 5e-4, err
    assert err["v"] < 1e-4, err


def test_differences_are_integration_error():
    """Halving both steps divides every difference by ~4 (measured 3.9-4.0; trapezoid and RK4
    from the same equations: the trapezoid's h^2 error): the two models are the same
    equations, the remaining differences are ANDES's time discretisation."""
    e2, _, _ = _errors(smib_motor(), "IM2", 4, 1e-4, 1.0, 1.1, 1.25, dt=0.002, switch_eps=1e-7)
    e1, _, _ = _errors(smib_motor(), "IM2", 4, 1e-4, 1.0, 1.1, 1.25, dt=0.001, switch_eps=1e-7)
    for k in ("slip", "p", "q", "e1d", "e1q", "v"):
        assert 3.0 < e2[k] / e1[k] < 5.0, (k, e2, e1)


def test_stock_andes_event_step_costs_about_1e3_at_the_motor():
    """With ANDES's own 1e-4 s post-event step the errors grow to ~1e-3 (P, Q, EMF) and the
    slip is offset by ~2e-5 for the rest of the run: the pre-event derivatives of its first
    trapezoidal step after the fault, not a model difference."""
    err, _, _ = _errors(smib_motor(), "IM2", 4, 1e-4, 1.0, 1.1, 1.3)
    assert 1e-5 < err["slip"] < 5e-5, err
    assert 5e-4 < err["e1q"] < 3e-3 and err["q"] < 3e-3 and err["p"] < 3e-3, err


def test_wscc9_with_a_motor_matches_andes():
    """The motor at bus 5 of WSCC-9 replacing its 125 MW load; fault at bus 5 through 0.05 pu
    for 100 ms: the generators (through ``compare``) and the motor agree."""
    case = wscc9_motor()
    err, swing, ref = _errors(case, "IM5", 5, 0.05, 1.0, 1.1, 1.6, switch_eps=1e-7)
    assert swing > 0.01
    assert err["slip"] < 1e-5 and err["p"] < 1e-3 and err["q"] < 1e-3 and err["v"] < 1e-4, err
    res = compare(case, [Fault(5, 1.0, 1.1, x=0.05)], t_end=1.6, andes_result=ref)
    assert res["errors"]["angle_deg"] < 0.05 and res["errors"]["speed_pu"] < 2e-5, res["errors"]
    assert res["errors"]["vbus_pu"] < 2e-4, res["errors"]
