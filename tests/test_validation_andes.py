"""Validation against ANDES 2.0 on the same exported case and disturbance.

Tolerances: rotor angles within 1 degree over 5 s, speeds within 1e-4 pu, bus
voltages within 0.01 pu, for stable cases away from the stability boundary. ANDES runs with a
2 ms step (implicit trapezoid), dgenv with its default 2 ms RK4 step. Both use a fault
reactance of 1e-4 pu on the system base. The feeder cases run without the ROWEN/LFPI prime
movers, which ANDES does not have (constant mechanical torque in both tools).
"""

import numpy as np
import pytest

pytestmark = pytest.mark.slow

andes = pytest.importorskip("andes", reason="ANDES is not installed: pip install 'dgenv[test]' to run the validation")

from dgenv.cases import load_case  # noqa: E402
from dgenv.sim.engine import Simulator  # noqa: E402
from dgenv.sim.events import line_fault  # noqa: E402
from dgenv.validation.andes_run import run_andes_pflow  # noqa: E402
from dgenv.validation.compare import compare  # noqa: E402

XF = 1e-4

CASES = [
    # case, line (fault at the first bus), fault on, clearing, mode. A trip that islands a
    # microturbine (e.g. line 8-9) is not among them: with constant torque the island's
    # frequency falls without limit, which is not a case "away from the stability boundary".
    ("wscc9", (7, 5), 1.0, 1.05, "trip"),
    ("wscc9", (9, 6), 1.0, 1.07, "keep"),
    ("ieee37_3mt", (3, 17), 1.0, 1.10, "trip"),   # trip de-energises buses 17, 18, 27
    ("ieee37_3mt", (4, 5), 1.0, 1.10, "keep"),
    ("ieee37_3mt", (12, 26), 1.0, 1.15, "trip"),
]


def _case(name):
    return load_case(name, without=("LFPI", "ROWEN")) if name.startswith("ieee37") else load_case(name)


@pytest.mark.parametrize("name", ["wscc9", "wscc9_gencls", "ieee37_2mt", "ieee37_3mt"])
def test_power_flow_matches_andes(name):
    from dgenv.sim.powerflow import solve_power_flow

    case = load_case(name)
    ref = run_andes_pflow(case.to_dict())
    pf = solve_power_flow(case)
    for bus in pf.bus_ids:
        assert abs(pf.vm(bus) - ref["v"][bus]) < 1e-6, bus
        assert abs(pf.va(bus) - ref["a"][bus]) < 1e-6, bus


@pytest.mark.parametrize("name, line, t_on, t_off, mode", CASES)
def test_fault_trajectories_match_andes(name, line, t_on, t_off, mode):
    case = _case(name)
    net = Simulator(case, record="none").system.net
    events = line_fault(net, line[0], line[1], t_on, t_off, mode, x=XF)
    res = compare(case, events, t_end=5.0)
    assert not res["andes"]["suspect"], res["andes"]["warnings"]
    assert res["status"] == 0
    err = res["errors"]
    assert res["angle_swing_deg"] > 2.0          # the disturbance really moved the machines
    assert err["angle_deg"] < 1.0, err
    assert err["speed_pu"] < 1e-4, err
    assert err["vbus_pu"] < 0.01, err


def test_bolted_fault_and_small_reactance_agree():
    case = _case("ieee37_3mt")
    res = []
    for x in (0.0, XF):
        sim = Simulator(case, record="gens")
        sim.add_events(line_fault(sim.system.net, 4, 5, 0.2, 0.3, "keep", x=x))
        res.append(sim.run(1.5))
    assert np.degrees(np.abs(res[0].delta - res[1].delta).max()) < 0.2


def test_gast_governor_matches_andes():
    data = load_case("wscc9").to_dict()
    data["GAST"] = [{"idx": f"GAST_{g}", "syn": g, "Tn": 250.0, "R": 0.05, "VMAX": 1.2, "VMIN": 0.0,
                     "KT": 2.0, "AT": 1.2, "T1": 0.4, "T2": 0.1, "T3": 3.0, "Dt": 0.0} for g in ("G1", "G2", "G3")]
    case = load_case(data)
    net = Simulator(case, record="none").system.net
    res = compare(case, line_fault(net, 7, 5, 1.0, 1.05, "trip", x=XF), t_end=5.0)
    assert not res["andes"]["suspect"], res["andes"]["warnings"]
    err = res["errors"]
    assert err["angle_deg"] < 1.0 and err["speed_pu"] < 1e-4 and err["vbus_pu"] < 0.01, err
    # the governors act: the speed settles away from the no-governor trajectory
    plain = compare(load_case("wscc9"), line_fault(net, 7, 5, 1.0, 1.05, "trip", x=XF), t_end=5.0,
                    andes_result=res["andes"])
    assert plain["errors"]["speed_pu"] > 1e-4


def test_zip_loads_match_andes_without_fault():
    """A line trip with no fault keeps voltages above the ZIP vmin, where both tools agree."""
    from dgenv.sim.events import LineSwitch

    data = load_case("wscc9").to_dict()
    data["dynamics"]["load"] = {"p2p": 0.4, "p2i": 0.3, "p2z": 0.3, "q2q": 0.4, "q2i": 0.3, "q2z": 0.3}
    case = load_case(data)
    events = [LineSwitch(next(r["idx"] for r in case.records("Line") if {r["bus1"], r["bus2"]} == {6, 9}), 1.0)]
    from dgenv.validation.andes_run import run_andes
    from dgenv.validation.compare import to_andes_events

    ref = run_andes(case.to_dict(), to_andes_events(events), 5.0, 0.002, load_model=None)
    res = compare(case, events, t_end=5.0, andes_result=ref)
    assert not ref["suspect"], ref["warnings"]
    err = res["errors"]
    assert res["angle_swing_deg"] > 2.0
    assert err["angle_deg"] < 1.0 and err["speed_pu"] < 1e-4 and err["vbus_pu"] < 0.01, err


def test_simulator_bench_pairs_each_ratio_with_its_own_runs(monkeypatch):
    """``dgenv bench`` (quick): the ratios are the reported wall times' quotients, ANDES ran at its
    default step, every round runs every batch size, then the largest on one thread, then ANDES,
    and each size's sample is as many calls as make up the largest batch."""
    from dgenv.speed import simulator as bench

    calls = []                                          # (batch or "andes", wall time of the call)
    real_run, real_runner = bench._dgenv_run, bench._andes_runner

    def spy(case, batch, **kw):
        wall, traj = real_run(case, batch, **kw)
        calls.append((batch, wall))
        return wall, traj

    def counting_runner(case):
        once = real_runner(case)
        return lambda step: (calls.append(("andes", None)), once(step))[1]

    monkeypatch.setattr(bench, "_dgenv_run", spy)
    monkeypatch.setattr(bench, "_andes_runner", counting_runner)
    r = bench.run_bench(quick=True, repeat=2, progress=False)
    a = r["andes"]["default"]
    assert abs(a["tstep_s"] - 1 / 30) < 1e-9 and a["wall_s"] > 0
    assert r["ratio_single"] == pytest.approx(a["wall_s"] / r["dgenv"]["wall_s"])
    big = r["ratio_batched_B"]
    thr = r["dgenv"]["throughput_scenario_s_per_s"]
    assert r["ratio_batched"] == pytest.approx(thr[str(big)] * a["wall_s"] / bench.T_END)
    batches = [c for c, _ in calls]
    one_round = [1] * big + [big, big, "andes"]          # B = 1 (`big` calls), B = big, one thread, ANDES
    j = batches.index("andes") - len(one_round) + 1
    assert batches[j:j + 2 * len(one_round)] == one_round * 2
    rounds = [calls[j + k * len(one_round):j + (k + 1) * len(one_round)] for k in range(2)]
    best = {1: min(sum(w for _, w in rd[:big]) for rd in rounds), big: min(rd[big][1] for rd in rounds),
            "one": min(rd[big + 1][1] for rd in rounds)}
    assert thr["1"] == pytest.approx(big * bench.T_END / best[1])
    assert thr[str(big)] == pytest.approx(big * bench.T_END / best[big])
    one = r["dgenv"]["throughput_one_thread_scenario_s_per_s"][str(big)]
    assert one == pytest.approx(big * bench.T_END / best["one"])
    assert r["dgenv"]["thread_gain"] == pytest.approx(thr[str(big)] / one)
