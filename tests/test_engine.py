"""The engine: exact initialisation, batching, incremental stepping, islands, divergence."""

import numpy as np
import pytest

from dgenv.cases import list_cases
from dgenv.sim import layout as L
from dgenv.sim.engine import Simulator
from dgenv.sim.events import Fault, GenSwitch, LineSwitch, LoadStep, line_fault
from dgenv.sim.models import lfpi, sexs


@pytest.mark.parametrize("name", list_cases())
def test_flat_start_is_exact(cases, name):
    sim = Simulator(cases(name), dt=0.002, record="gens")
    assert np.abs(sim.derivatives()).max() < 1e-8
    x0 = sim.x.copy()
    traj = sim.run(10.0)
    assert sim.status[0] == 0
    assert np.abs(sim.x - x0).max() < 1e-6
    sync = sim.system.sync_slots                 # motors run at their slip
    assert np.abs(traj.omega[:, :, sync] - 1.0).max() < 1e-9


def test_batch_equals_individual_runs(cases):
    case = cases("ieee37_3mt")
    specs = [("trip", 4, 5, 0.10), ("keep", 8, 9, 0.15), ("trip", 30, 31, 0.12)]
    batch = Simulator(case, batch=len(specs), record="gens")
    for b, (mode, a, c, dur) in enumerate(specs):
        batch.add_events(line_fault(batch.system.net, a, c, 0.5, 0.5 + dur, mode), scenarios=[b])
    batch.set_param("IEEEST", "PSS_MT2", "KS", [1.0, 3.0, 0.5])
    tb = batch.run(2.0)
    for b, (mode, a, c, dur) in enumerate(specs):
        one = Simulator(case, record="gens")
        one.add_events(line_fault(one.system.net, a, c, 0.5, 0.5 + dur, mode))
        one.set_param("IEEEST", "PSS_MT2", "KS", [1.0, 3.0, 0.5][b])
        t1 = one.run(2.0)
        np.testing.assert_allclose(tb.delta[b], t1.delta[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(tb.vt[b], t1.vt[0], rtol=0, atol=1e-12)


def test_incremental_advance_equals_one_run(cases):
    case = cases("ieee37_3mt")
    a = Simulator(case, record="gens")
    a.add_events(line_fault(a.system.net, 8, 9, 0.3, 0.42, "trip"))
    ta = a.run(1.0)
    b = Simulator(case, record="gens")
    b.add_events(line_fault(b.system.net, 8, 9, 0.3, 0.42, "trip"))
    for _ in range(50):
        b.advance(0.02)
    tb = b.trajectory()
    np.testing.assert_array_equal(ta.t, tb.t)
    np.testing.assert_allclose(ta.delta, tb.delta, atol=1e-12, rtol=0)


def test_incremental_advance_with_zip_loads_agrees_to_the_solver_tolerance(cases):
    """The ship's ZIP loads are solved iteratively from the last solution: 20 ms calls and one
    run differ only by the solver's tolerance (a call's closing record solves the network once
    more), not bit for bit as on the linear feeders."""
    case = cases("aens")
    runs = []
    for chunked in (False, True):
        sim = Simulator(case, record="gens", parallel=False)
        sim.add_events([Fault(sim.system.net.bus_ids[3], 0.1, 0.12)])
        if chunked:
            for _ in range(50):
                sim.advance(0.02)
            runs.append(sim.trajectory())
        else:
            runs.append(sim.run(1.0))
    assert np.abs(runs[0].omega - 1.0).max() > 1e-3                  # the fault does shake the ship
    np.testing.assert_allclose(runs[0].omega, runs[1].omega, atol=1e-10, rtol=0)
    np.testing.assert_allclose(runs[0].vt, runs[1].vt, atol=1e-9, rtol=0)


def test_add_actions_equals_add_events_and_checks_its_input(cases):
    case = cases("ieee37_3mt")
    a = Simulator(case, record="gens")
    b = Simulator(case, record="gens")
    a.advance(0.1)
    b.advance(0.1)
    events = line_fault(a.system.net, 8, 9, 0.15, 0.27, "trip")
    a.add_events(events)
    rel = sorted(((t - 0.1, act) for ev in events for t, act in ev.actions()), key=lambda p: p[0])
    b.add_actions(rel, t0=0.1)
    np.testing.assert_array_equal(a.run(1.0).delta, b.run(1.0).delta)
    c = Simulator(case)
    c.advance(0.1)
    with pytest.raises(ValueError, match="sorted"):
        c.add_actions([(0.2, ("fault_off", 5)), (0.1, ("fault_on", 5, 0.0, 0.0, 0))])
    with pytest.raises(ValueError, match="past"):
        c.add_actions([(0.05, ("fault_on", 5, 0.0, 0.0, 0))])
    with pytest.raises(ValueError, match="bus 99"):
        c.add_actions([(0.1, ("fault_on", 99, 0.0, 0.0, 0))], t0=0.1)
    assert all(p == [] for p in c._pending)                             # nothing half-queued


def test_parameters_change_between_advances(cases):
    case = cases("ieee37_3mt")
    sim = Simulator(case, batch=2, record="gens")
    sim.add_events(line_fault(sim.system.net, 8, 9, 0.1, 0.25, "keep"))
    sim.advance(0.3)
    sim.set_param("IEEEST", "PSS_MT1", "KS", 5.0, scenarios=[1])
    sim.advance(1.0)
    assert sim.get_param("IEEEST", "PSS_MT1", "KS").tolist() == [1.0, 5.0] or \
        sim.get_param("IEEEST", "PSS_MT1", "KS")[1] == 5.0
    tr = sim.trajectory()
    k = np.searchsorted(tr.t, 0.3)
    np.testing.assert_array_equal(tr.omega[0, : k + 1], tr.omega[1, : k + 1])
    assert np.abs(tr.omega[0, -1] - tr.omega[1, -1]).max() > 1e-7


def test_events_land_on_exact_times(cases):
    """A clearing time off the step grid gives the same answer as a finer step."""
    case = cases("wscc9")
    res = []
    for dt in (0.004, 0.001):
        sim = Simulator(case, dt=dt, record="gens", record_every=int(round(0.02 / dt)))
        sim.add_events(line_fault(sim.system.net, 7, 5, 0.1013, 0.1847, "keep"))
        res.append(sim.run(1.0).delta[0])
    assert np.degrees(np.abs(res[0] - res[1])).max() < 0.01


def test_dead_island_is_deenergised_and_live_island_runs(cases):
    case = cases("ieee37_3mt")
    sim = Simulator(case, batch=2)
    # 3-17 feeds buses 17, 18, 27 only: no source there
    sim.add_events([LineSwitch("L3-17", 0.1)], scenarios=[0])
    # 4-5 islands MT1 (bus 6) and MT2 (bus 12) with everything downstream of bus 5
    sim.add_events(line_fault(sim.system.net, 4, 5, 0.1, 0.2, "trip"), scenarios=[1])
    tr = sim.run(2.0)
    assert np.all(np.isfinite(tr.vbus)) and np.all(np.isfinite(tr.delta))
    after = tr.t > 0.15
    for bus in (17, 18, 27):
        assert np.all(tr.bus_v(bus, 0)[after] == 0.0)
    assert tr.bus_v(3, 0)[after].min() > 0.9
    # the island keeps its voltage and runs at its own frequency
    late = tr.t > 1.0
    assert tr.bus_v(9, 1)[late].min() > 0.5
    mt1, mt3 = tr.gen("MT1"), tr.gen("MT3")
    assert abs(tr.omega[1, -1, mt1] - tr.omega[1, -1, mt3]) > 1e-3


def test_generator_trip_and_reconnection(cases):
    case = cases("ieee37_3mt")
    sim = Simulator(case)
    sim.add_events([GenSwitch("MT2", 0.2, online=False), GenSwitch("MT2", 0.6, online=True)])
    tr = sim.run(1.5)
    g = tr.gen("MT2")
    off = (tr.t > 0.21) & (tr.t < 0.59)
    assert np.all(np.abs(tr.pe[0, off, g]) < 1e-12)
    assert tr.omega[0, off, g][-1] > 1.0           # unloaded machine accelerates
    assert np.abs(tr.pe[0, tr.t > 0.61, g]).max() > 0.01
    assert np.all(np.isfinite(tr.vbus))


def test_load_step_changes_power(cases):
    sim = Simulator(cases("ieee37_3mt"))
    sim.add_events([LoadStep(0.1, 0.0, bus=2)])
    tr = sim.run(0.5)
    assert tr.bus_v(2)[-1] > tr.bus_v(2)[0]      # losing 210 kW raises the voltage


def test_overspeed_is_flagged_not_returned_as_numbers(cases):
    sim = Simulator(cases("ieee37_3mt"), batch=2, omega_limit=0.05)
    sim.add_events([Fault(5, 0.1, 3.0)], scenarios=[1])   # a 2.9 s bolted fault
    tr = sim.run(3.0)
    assert sim.status[0] == 0 and sim.status[1] != 0
    assert "at t =" in sim.status_text(1)
    k = np.searchsorted(tr.t, sim.t_stop[1]) + 1
    assert np.all(np.isnan(tr.delta[1, k:])) and np.all(np.isfinite(tr.delta[0]))


def test_a_disconnected_machine_running_up_does_not_stop_the_scenario(cases):
    """Tripped at full load, a ship generator (H = 0.1 s) runs up past the speed guard on its
    governor; it feeds nothing, so the rest of the ship (its side separated by the bus-tie,
    as the ship's design intends) goes on being simulated."""
    sim = Simulator(cases("aens"), batch=2, record="gens")
    g = sim.system.gen_ids.index("G_P")
    sim.add_events([GenSwitch("G_P", 0.1), LineSwitch("TIE", 0.1)], scenarios=[0])
    tr = sim.run(2.0)
    assert sim.status[0] == 0 and np.nanmax(tr.omega[0, :, g]) > 1 + sim.omega_limit
    assert np.all(np.isfinite(tr.omega[0])) and abs(tr.omega[0, -1, 1 - g] - 1.0) < 0.1
    assert np.nanmax(np.abs(tr.omega[1, :, :2] - 1.0)) < 1e-6            # undisturbed twin


def test_thread_count_does_not_change_results_and_is_restored(cases):
    """``Simulator(num_threads=...)``: the thread-pool kernel on 1, every and numba's current
    count of threads gives the same bits, and leaves numba's thread count as it found it."""
    import numba

    case = cases("ieee37_3mt")
    top = numba.config.NUMBA_NUM_THREADS
    before = numba.get_num_threads()
    runs = []
    for n in (1, top, None):
        sim = Simulator(case, batch=5, record="gens", num_threads=n)
        for b, dur in enumerate((0.05, 0.08, 0.11, 0.14, 0.30)):
            sim.add_events(line_fault(sim.system.net, 4, 5, 0.2, 0.2 + dur, "trip"), scenarios=[b])
        tr = sim.run(1.0)
        assert numba.get_num_threads() == before
        runs.append((tr.delta, tr.omega, tr.vt, sim.x.copy(), sim.j_speed.copy(), sim.status.copy()))
    for other in runs[1:]:
        for a, b in zip(runs[0], other):
            assert np.array_equal(a, b, equal_nan=True)
    assert not np.array_equal(runs[0][0][0], runs[0][0][3])     # the scenarios differ
    for bad in (0, top + 1, 1.5, "2"):
        with pytest.raises(ValueError, match="num_threads"):
            Simulator(case, batch=2, num_threads=bad)


def test_bad_inputs_raise_clear_errors(cases):
    case = cases("ieee37_3mt")
    sim = Simulator(case)
    with pytest.raises(ValueError, match="bus 99"):
        sim.add_events([Fault(99, 0.1, 0.2)])
    with pytest.raises(ValueError, match="t_off"):
        Fault(5, 0.2, 0.1)
    with pytest.raises(KeyError, match="no line between|between buses"):
        line_fault(sim.system.net, 4, 9, 0.1, 0.2)
    with pytest.raises(ValueError, match="clear mode"):
        line_fault(sim.system.net, 4, 5, 0.1, 0.2, mode="open")
    with pytest.raises(ValueError, match="multiple of dt"):
        sim.advance(0.0031)
    with pytest.raises(KeyError, match="KQ"):
        sim.set_param("IEEEST", "PSS_MT1", "KQ", 1.0)
    with pytest.raises(ValueError, match="LSMIN"):
        sim.set_param("IEEEST", "PSS_MT1", "LSMIN", 5.0)
    assert sim.get_param("IEEEST", "PSS_MT1", "LSMIN")[0] < 0     # the bad value was not kept
    with pytest.raises(ValueError, match="dt"):
        Simulator(case, dt=0.06)                                   # beyond the 50 ms ceiling
    with pytest.raises(ValueError, match="kw"):
        sim.set_param("LFPI", "LFPI_MT1", "kw", -5.0)              # a negative anti-windup rate
    with pytest.raises(ValueError, match="past"):
        sim.advance(0.2)
        sim.add_events([Fault(5, 0.1, 0.3)])
    assert L.NSTATE == len(L.STATE_NAMES)


def test_default_step_follows_the_models(cases):
    from dgenv.sim.engine import choose_step

    assert Simulator(cases("wscc9"), record="none").dt == 0.005
    sim = Simulator(cases("ieee37_3mt"), record="none")
    assert sim.dt == 0.005                       # the LFPI anti-windup (kw = 858 1/s) sets no bound
    system = sim.system
    system.exc[:, sexs.C_TE] = 0.0004          # a much faster exciter asks for a smaller step
    assert choose_step(system) == 0.0005


def test_line_trip_and_restore_returns_to_the_operating_point(cases):
    sim = Simulator(cases("ieee37_3mt"), record="gens")
    x0 = sim.x.copy()
    sim.add_events([LineSwitch("L16-30", 0.2), LineSwitch("L16-30", 0.5, close=True)])
    tr = sim.run(30.0)
    assert sim.status[0] == 0
    assert np.abs(tr.pe[0, tr.t > 0.25][0] - tr.pe[0, 0]).max() > 1e-3     # the trip moved them
    assert np.abs(sim.x[0, :, L.X_DELTA] - x0[0, :, L.X_DELTA]).max() < 1e-3


def test_numerical_divergence_is_flagged_per_scenario(cases):
    sim = Simulator(cases("wscc9"), batch=3, record="gens")
    sim.mach[1, 0, L.M_M] = 0.0          # a zero inertia in scenario 1 only: dw/dt is not finite
    sim.add_events([Fault(7, 0.1, 0.15)])
    tr = sim.run(0.5)
    assert sim.status.tolist() == [0, 1, 0]
    assert "non-finite" in sim.status_text(1)
    assert np.all(np.isnan(tr.delta[1, 2:])) and np.all(np.isfinite(tr.delta[[0, 2]]))
    np.testing.assert_array_equal(tr.delta[0], tr.delta[2])


def test_kept_records_are_written_in_place_and_stay_with_their_trajectory(cases):
    """Records kept across calls go in place after the rows kept before (no copy at the end: a
    trajectory shares the simulator's arrays); a scenario stopped in an earlier call gets NaN in
    the later rows only; a trajectory given out keeps its values through a reset and a new run."""
    from dgenv.sim.kernel import ST_GUIDED

    sim = Simulator(cases("wscc9"), batch=2, record="gens")
    sim.add_events([Fault(7, 0.1, 0.15)])
    first = sim.run(0.3)
    assert np.shares_memory(first.delta, sim.trajectory().delta)
    before = first.delta.copy()
    sim.status[1] = ST_GUIDED                         # stopped from outside, as the GPSO does
    sim.advance(0.2)
    tr = sim.trajectory()
    n = before.shape[1]
    assert tr.delta.shape[1] == n + int(round(0.2 / sim.dt))
    np.testing.assert_array_equal(tr.delta[:, :n], before)
    assert np.all(np.isnan(tr.delta[1, n:])) and np.all(np.isfinite(tr.delta[0]))
    kept = tr.delta.copy()
    sim.reset()
    sim.add_events([Fault(5, 0.05, 0.2)])
    sim.run(0.5)
    np.testing.assert_array_equal(tr.delta, kept)


def test_reactive_power_record_matches_the_power_flow(cases):
    """At rest the recorded P and Q of each machine equal the power-flow generation it replaces."""
    case = cases("wscc9")
    sim = Simulator(case, record="gens")
    tr = sim.run(0.1)
    gen_of = {r["idx"]: r["gen"] for r in case.records("GENROU")}
    for g, gid in enumerate(sim.system.gen_ids):
        s0 = sim.system.pf.gen_s[gen_of[gid]]
        assert tr.pe[0, -1, g] == pytest.approx(s0.real, abs=1e-6)
        assert tr.qe[0, -1, g] == pytest.approx(s0.imag, abs=1e-6)
    assert np.abs(tr.qe[0, 0]).max() > 0.01          # not trivially zero


def test_etd_weights_are_classical_rk4_at_zero_and_continuous():
    from dgenv.sim.etd import etd_coefficients

    e, q, f1, f2, f3 = etd_coefficients(0.0, 0.01)
    assert (e, q) == (1.0, 0.005) and np.allclose([f1, f2, f3], 1 / 6, rtol=0, atol=1e-15)
    for z in (-0.2499999, -0.2500001, -4.29, -40.0):         # the series/closed-form switch at |z| = 0.25
        e, q, f1, f2, f3 = etd_coefficients(z, 1.0)
        assert abs(e + (-z) * (f1 + 4 * f2 + f3) - 1.0) < 1e-12    # N = kw*xi, constant xi: kept exactly
        assert abs(q - (np.exp(z / 2) - 1) / z) < 1e-12
    lo, hi = etd_coefficients(-0.2499999, 1.0), etd_coefficients(-0.2500001, 1.0)
    assert np.allclose(lo, hi, rtol=0, atol=5e-7)                # z differs by 2e-7, slopes are O(1)


def test_saturated_lfpi_at_5ms_tracks_a_small_step_run(cases):
    """A 150 ms fault at bus 15 drives MT3's PI (kw = 858 1/s: classical RK4 needs dt <= 3.2 ms)
    into its upper limit; the exponential treatment at 5 ms follows a 0.25 ms run."""
    runs = {}
    for dt in (0.005, 0.00025):
        sim = Simulator(cases("ieee37_3mt"), dt=dt, record="gens", record_every=round(0.005 / dt))
        sim.add_events([Fault(15, 0.1, 0.25)])
        xi_max = 0.0
        for _ in range(150):
            sim.advance(0.02)
            xi_max = max(xi_max, sim.x[0, 2, L.X_GOV + 4])
        runs[dt] = (sim.trajectory(), xi_max, sim.status[0])
    (fine, xi_fine, st_fine), (coarse, _, st_coarse) = runs[0.00025], runs[0.005]
    assert st_fine == st_coarse == 0
    assert xi_fine > sim.gov[0, 2, lfpi.C_UMAX] + 0.3            # the PI integrator was deep in saturation
    assert np.degrees(np.abs(coarse.delta - fine.delta)).max() < 0.3
    assert np.abs(coarse.omega - fine.omega).max() < 1e-4


def test_a_tripped_microturbine_holds_its_speed_in_speed_mode(cases):
    """With its breaker open the LFPI governs speed (reference 1 + wslip): bounded, then settled."""
    sim = Simulator(cases("ieee37_3mt"), record="gens", record_every=20)
    sim.advance(0.2)
    sim.set_online("MT1", False)
    tr = sim.run(90.0)
    w = tr.omega[0, :, 0]
    wslip = sim.gov[0, 0, lfpi.C_WSLIP]
    assert sim.status[0] == 0 and 1.05 < w.max() < 1.2          # a full-load rejection, then braked
    assert abs(w[-1] - (1.0 + wslip)) < 5e-4                    # isochronous on its reference
    assert abs(tr.omega[0, -1, 1] - 1.0) < 1e-4                 # the grid-connected units are unmoved
    with pytest.raises(ValueError, match="wti"):
        sim.set_param("LFPI", "LFPI_MT1", "wti", 0.0)


def test_unwinding_a_rotor_keeps_its_phasor(cases):
    sim = Simulator(cases("ieee37_3mt"), record="all")
    sim.advance(0.1)
    sim.set_online("MT1", False)
    sim.x[0, 0, L.X_DELTA] += 6 * np.pi                      # three turns of slip
    sim.advance(0.02)
    before = sim.x[0, 0, L.X_DELTA]
    sim.unwind_rotor("MT1")
    after = sim.x[0, 0, L.X_DELTA]
    assert abs(after - before) > 18.0 and abs(np.exp(1j * after) - np.exp(1j * before)) < 1e-9   # whole turns
    assert abs(after - np.angle(sim.trajectory().vphasor[0, -1, sim.system.gen_bus[0]])) < np.pi
    with pytest.raises(KeyError, match="synchronous"):
        sim.unwind_rotor("nope")
    with pytest.raises(ValueError, match="record='all'"):
        Simulator(cases("ieee37_3mt"), record="gens").unwind_rotor("MT1")


@pytest.mark.parametrize("case, points", [
    ("ieee37_3mt", [(1.0, 1.0, 1.0), (0.8, 0.9, 1.0), (1.0, 1.0, 1.5)]),
    ("aens", [(1.0, 1.0, 1.0), (0.7, 1.0, 1.0)]),
])
def test_operating_points_in_one_batch_equal_their_own_simulators(case, points):
    """Scenarios at different operating points advanced in one Simulator (``add_point``) give,
    bit for bit, what a Simulator of each point gives: a line-to-ground fault (its shunt depends
    on the point's sequence impedances), a generator trip and a parameter change on one."""
    from dgenv.scenarios import system_for

    systems = [system_for(case, *p) for p in points]
    net = systems[0].net
    a, c = (4, 5) if case == "ieee37_3mt" else (net.line_from[0], net.line_to[0])
    a, c = (net.bus_ids[a], net.bus_ids[c]) if case == "aens" else (a, c)
    gen = systems[0].gen_ids[0]

    def load(sim, scenarios=None):
        sim.add_events(line_fault(sim.system.net, a, c, 0.1, 0.2, "keep", code=1), scenarios=scenarios)
        sim.add_events([GenSwitch(gen, 0.5, False)], scenarios=scenarios)

    together = Simulator(systems[0], batch=2 * len(points), record="all")
    assert [together.add_point(s) for s in systems[1:]] == list(range(1, len(points)))
    together.reset(None, point=[k // 2 for k in range(2 * len(points))])
    assert together.point.tolist() == [k // 2 for k in range(2 * len(points))]
    load(together, scenarios=list(range(0, 2 * len(points), 2)))     # even scenarios disturbed
    for _ in range(40):
        together.advance(0.02)
    tt = together.trajectory()
    for k, s in enumerate(systems):
        own = Simulator(s, batch=2, record="all")
        load(own, scenarios=[0])
        for _ in range(40):
            own.advance(0.02)
        to = own.trajectory()
        for b in range(2):
            np.testing.assert_array_equal(tt.delta[2 * k + b], to.delta[b])
            np.testing.assert_array_equal(tt.vphasor[2 * k + b], to.vphasor[b])
    assert not np.array_equal(tt.vt[0], tt.vt[2])                    # the points do differ


def test_add_point_refuses_another_case_and_reset_a_point_it_lacks(cases):
    from dgenv.scenarios import system_for

    sim = Simulator(system_for("ieee37_3mt"), batch=2, record="gens")
    with pytest.raises(ValueError, match="not an operating point of .*differ"):
        sim.add_point(system_for("ieee37_2mt"))
    with pytest.raises(TypeError, match="DynamicSystem"):
        sim.add_point(cases("ieee37_3mt"))
    with pytest.raises(ValueError, match=r"point must be an operating point index in \[0, 1\)"):
        sim.reset([0], point=1)
    for bad in ([0, 0, 0], 0.0, [-1, 0]):       # a count that fits neither one nor one per scenario; a float
        with pytest.raises(ValueError, match=r"point must be .* one per scenario, got"):
            sim.reset([0, 1], point=bad)
    assert sim.point.tolist() == [0, 0]
