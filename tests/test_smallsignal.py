"""Small-signal analysis (dgenv.smallsignal): linearisation, modal quantities, PSS damping objective.

The ANDES comparisons need ANDES 2.0 and are skipped without it; everything else runs alone.
"""

import json
import math
import tempfile
import time

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from dgenv import smallsignal as ss
from dgenv.cases import load_case
from dgenv.sim import layout as L
from dgenv.sim.engine import Simulator
from dgenv.sim.powerflow import solve_power_flow


def _andes():
    return pytest.importorskip("andes", reason="ANDES is not installed: pip install 'dgenv[test]'")


def _andes_eig(case):
    """ANDES 2.0 ``EIG`` on the exported case: (eigenvalues, state matrix, state names)."""
    _andes()
    from dgenv.validation.andes_run import _load, _quiet_andes

    with tempfile.TemporaryDirectory(prefix="dgenv_eig_") as tmp, _quiet_andes():
        s, _, _ = _load(case.to_dict(), None, tmp)
        s.setup()
        s.PFlow.run()
        assert s.PFlow.converged
        assert s.EIG.run()
        return np.array(s.EIG.mu), np.array(s.EIG.As), [str(n) for n in s.EIG.x_name]


# ---------------------------------------------------------------------------------------------
# (a) against ANDES and against a hand derivation


def test_wscc9_eigenvalues_match_andes():
    case = load_case("wscc9")
    mu, _, names = _andes_eig(case)
    res = ss.linearise(case)
    # same state set: GENROU 6 + EXST1 4 (TR > 0 and TB > 0, so vm and ll are states in both)
    assert res.n == len(mu) == len(names) == 30
    lam = res.eigenvalues
    rows, cols = linear_sum_assignment(np.abs(lam[:, None] - mu[None, :]))
    zero = np.abs(mu[cols]) < 1e-6
    # no infinite bus and D = 0 without governors: two zero eigenvalues in both tools
    assert zero.sum() == 2 and res.is_zero.sum() == 2
    assert np.all(res.is_zero[rows[zero]])
    assert np.abs(lam[rows[zero]]).max() < 1e-4
    rel = np.abs(lam[rows[~zero]] - mu[cols[~zero]]) / np.abs(mu[cols[~zero]])
    # required: below 1e-3; measured 7e-8 (docs/smallsignal.md)
    assert rel.max() < 1e-3, rel.max()
    em = [i for i in range(res.n) if lam[i].imag > 1.0]
    assert sorted(round(res.freq_hz[i], 2) for i in em) == [1.34, 2.16]


def test_wscc9_state_matrix_matches_andes_entrywise():
    """ANDES's reduced A_s = fx - fy gy^-1 gx and our finite difference of the reduced f."""
    case = load_case("wscc9")
    _, a_andes, names = _andes_eig(case)
    res = ss.linearise(case)
    exst1 = {"LG_y": "vm", "LL_x": "ll", "LR_y": "vr", "WF_x": "wf"}

    def ours(name):
        var, model, dev = name.split()
        return f"GENROU {dev} {var}" if model == "GENROU" else f"EXST1 EXST1_{dev} {exst1[var]}"

    perm = [res.states.index(ours(n)) for n in names]
    a = res.A[np.ix_(perm, perm)]
    nz = np.abs(a_andes) > 1e-9
    assert np.all(np.abs(a[~nz]) < 1e-9)                     # same sparsity
    assert (np.abs(a[nz] - a_andes[nz]) / np.abs(a_andes[nz])).max() < 1e-4


def _classical_state_matrix(case):
    """Kron-reduced classical-model A (states delta_i, omega_i per machine), built by hand.

    Network: pi lines, loads as admittances conj(S)/|V|^2 at the power-flow voltage, E' behind
    j xd1; Pe_i = Re(E_i conj(sum_j Yr_ij E_j)), K_ij = dPe_i/d delta_j (Anderson & Fouad ch. 2).
    """
    pf = solve_power_flow(case)
    buses = [b["idx"] for b in case.records("Bus")]
    k = {b: i for i, b in enumerate(buses)}
    nb = len(buses)
    v = np.array([pf.vm(b) * np.exp(1j * pf.va(b)) for b in buses])
    y = np.zeros((nb, nb), dtype=complex)
    for ln in case.records("Line"):
        i, j = k[ln["bus1"]], k[ln["bus2"]]
        ys = 1.0 / complex(ln["r"], ln["x"])
        t = ln["tap"]
        y[i, i] += (ys + 0.5j * ln["b"]) / t**2
        y[j, j] += ys + 0.5j * ln["b"]
        y[i, j] -= ys / t
        y[j, i] -= ys / t
    for ld in case.records("PQ"):
        i = k[ld["bus"]]
        y[i, i] += complex(ld["p0"], -ld["q0"]) / abs(v[i]) ** 2
    gens = case.records("GENCLS")
    ng = len(gens)
    yfull = np.zeros((nb + ng, nb + ng), dtype=complex)
    yfull[:nb, :nb] = y
    e = np.zeros(ng, dtype=complex)
    m = np.zeros(ng)
    for g, rec in enumerate(gens):
        i = k[rec["bus"]]
        zb = case.mva / rec["Sn"]
        xd1 = rec["xd1"] * zb
        yg = 1.0 / (1j * xd1)
        yfull[nb + g, nb + g] += yg
        yfull[i, i] += yg
        yfull[i, nb + g] -= yg
        yfull[nb + g, i] -= yg
        s = pf.gen_s[rec["gen"]]
        e[g] = v[i] + 1j * xd1 * np.conj(s / v[i])
        m[g] = rec["M"] / zb
    yr = yfull[nb:, nb:] - yfull[nb:, :nb] @ np.linalg.solve(yfull[:nb, :nb], yfull[:nb, nb:])
    kmat = np.zeros((ng, ng))
    for i in range(ng):
        for j in range(ng):
            if i != j:
                d = np.angle(e[i]) - np.angle(e[j])
                kmat[i, j] = abs(e[i]) * abs(e[j]) * (yr[i, j].real * math.sin(d) - yr[i, j].imag * math.cos(d))
        kmat[i, i] = -kmat[i].sum()
    wb = 2 * math.pi * case.freq
    a = np.zeros((2 * ng, 2 * ng))
    for i in range(ng):
        a[2 * i, 2 * i + 1] = wb
        a[2 * i + 1, 0::2] = -kmat[i] / m[i]
    return a, [f"GENCLS {r['idx']} {s}" for r in gens for s in ("delta", "omega")]


def test_wscc9_gencls_matches_kron_reduced_classical_model():
    case = load_case("wscc9_gencls")
    a_hand, names = _classical_state_matrix(case)
    res = ss.linearise(case)
    assert res.states == names                               # only delta, omega: flux columns excluded
    assert np.abs(res.A - a_hand).max() < 1e-6 * np.abs(a_hand).max()
    lam_hand = np.sort_complex(np.linalg.eigvals(a_hand))
    osc = np.sort(res.freq_hz[res.eigenvalues.imag > 1.0])
    assert np.allclose(osc, np.sort(np.abs(lam_hand.imag[lam_hand.imag > 1.0])) / (2 * math.pi), rtol=1e-6)


def test_ieee37_without_pss_matches_andes():
    """Feeder with SEXS, constant mechanical power: every mode within 1e-4 of ANDES's.

    (With IEEEST in the model ANDES 2.0.0's EIG leaves the stabiliser unconnected: its local
    modes do not change with KS; see docs/smallsignal.md.)"""
    case = load_case("ieee37_3mt", without=("LFPI", "ROWEN", "IEEEST"))
    mu, _, _ = _andes_eig(case)
    res = ss.linearise(case)
    assert res.n == len(mu) == 24
    rows, cols = linear_sum_assignment(np.abs(res.eigenvalues[:, None] - mu[None, :]))
    rel = np.abs(res.eigenvalues[rows] - mu[cols]) / np.abs(mu[cols])
    assert rel.max() < 1e-4, rel.max()


# ---------------------------------------------------------------------------------------------
# (b) formulas, (c) participation factors


def test_damping_and_frequency_of_a_second_order_system():
    wn, zeta = 2 * math.pi * 1.5, 0.1
    a = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    res = ss.eigen_analysis(a, ["x", "v"])
    assert res.eigenvalues[0].imag > 0                        # positive frequency of the pair first
    assert np.allclose(res.damping, zeta, rtol=1e-12)
    assert np.allclose(res.freq_hz, 1.5 * math.sqrt(1 - zeta**2), rtol=1e-12)
    assert ss.min_damping_ratio(a, (1.0, 2.0)) == pytest.approx(zeta, rel=1e-12)
    assert math.isnan(ss.min_damping_ratio(a, (2.0, 3.0)))   # no mode in that band
    stack = np.stack([a, np.array([[0.0, 1.0], [-wn**2, -0.6 * wn]])])
    assert np.allclose(ss.min_damping_ratio(stack, (0.5, 2.0)), [0.1, 0.3])
    assert np.allclose(ss.damping_ratio([-2.0, 3.0, -1 + 1j]), [1.0, -1.0, 1 / math.sqrt(2)])
    assert math.isnan(ss.damping_ratio([0.0])[0])


def test_participation_factors_sum_to_one_and_match_kundur():
    res = ss.linearise("wscc9")
    assert np.allclose(res.participation.sum(axis=0), 1.0, atol=1e-12)
    assert np.all(res.participation >= 0)
    assert np.allclose(res.participation_complex.sum(axis=0), 1.0, atol=1e-9)
    # left eigenvectors: psi A = lambda psi, psi_i phi_j = delta_ij (away from the zero pair)
    live = ~res.is_zero
    assert np.allclose(res.left[live] @ res.A, res.eigenvalues[live, None] * res.left[live], atol=1e-6)
    # Kundur's p_ki = phi_ki (Phi^-1)_ik equals ours on every non-zero mode
    lam, phi = np.linalg.eig(res.A)
    psi = np.linalg.inv(phi)
    for i in np.flatnonzero(live):
        j = int(np.argmin(np.abs(lam - res.eigenvalues[i])))
        p = np.abs(phi[:, j] * psi[j]) / np.abs(phi[:, j] * psi[j]).sum()
        assert np.allclose(p, res.participation[:, i], atol=1e-6)
    # the two electromechanical modes belong to G2 (1.34 Hz) and G3 (2.16 Hz)
    for f, gen in ((1.34, "G2"), (2.16, "G3")):
        i = int(np.argmin(np.abs(res.freq_hz - f) + 10 * (res.eigenvalues.imag <= 0)))
        top = [s for s, _ in res.dominant_states(i, top=2)]
        assert top and {t.split()[1] for t in top} == {gen} and {t.split()[2] for t in top} == {"delta", "omega"}


def test_participation_of_a_triangular_matrix_is_the_identity():
    a = np.array([[-1.0, 3.0, 0.5], [0.0, -2.0, 4.0], [0.0, 0.0, -5.0]])
    res = ss.eigen_analysis(a)
    order = [int(np.argmin(np.abs(res.eigenvalues - d))) for d in np.diag(a)]
    assert np.allclose(res.participation[:, order], np.eye(3), atol=1e-12)


# ---------------------------------------------------------------------------------------------
# active states, other cases, speed


def test_active_states_follow_the_models():
    assert len(ss.state_names("wscc9_gencls")) == 6
    data = load_case("wscc9").to_dict()
    data["EXST1"][0]["TR"] = 0.0                              # no transducer state on G1
    data["EXST1"][1]["TB"] = data["EXST1"][1]["TC"] = 0.0     # no lead-lag state on G2
    res = ss.linearise(load_case(data))
    assert res.n == 28
    assert "EXST1 EXST1_G1 vm" not in res.states and "EXST1 EXST1_G2 ll" not in res.states
    assert res.is_zero.sum() == 2                             # only the angle/speed pair
    sim = Simulator(load_case("ieee37_3mt"), record="none")
    n0 = ss.linearise(sim).n
    sim.set_param("IEEEST", "PSS_MT1", "u", 0.0)              # stabiliser out of service
    names = ss.linearise(sim).states
    assert len(names) == n0 - 3 and not any(s.startswith("IEEEST PSS_MT1") for s in names)
    mask = ss.active_state_mask("ieee37_mt_sofc")
    assert mask.sum() == len(ss.state_names("ieee37_mt_sofc"))


@pytest.mark.parametrize("name, n_zero", [("ieee37_mt_sofc", 0), ("aens", 1), ("ieee37_2mt", 0)])
def test_other_cases_linearise_at_an_equilibrium(name, n_zero):
    res = ss.linearise(name)
    assert res.residual < 1e-8
    assert not res.nonsmooth
    assert res.is_zero.sum() == n_zero                        # aens: no infinite bus, droop governors
    assert np.all(res.eigenvalues.real[~res.is_zero] < 0)
    assert np.all(np.any(res.A != 0, axis=1))                # no active state is a frozen constant
    if name == "ieee37_mt_sofc":
        assert any(s.startswith("SOFC ") and s.endswith(" i_fc") for s in res.states)
        assert not any(s.startswith("SOFC") and s.endswith("omega") for s in res.states)
    if name == "aens":
        assert any(s.startswith("Motor3") for s in res.states) and any(s.startswith("RGOV") for s in res.states)


def test_linearisation_predicts_the_nonlinear_response():
    """exp(A t) dx0 against the simulator's own RK4 run from x0 + dx0 (PSS, ROWEN, LFPI included)."""
    sim = Simulator(load_case("ieee37_3mt"), record="none")
    res = ss.linearise(sim)
    mask = ss.active_state_mask(sim)
    x0 = sim.x[0].copy()
    dx0 = np.zeros(res.n)
    dx0[res.states.index("GENROU MT1 omega")] = 1e-5
    sim.x[0][mask] += dx0
    t = 0.5
    sim.advance(t)
    lin = scipy.linalg.expm(res.A * t) @ dx0
    got = (sim.x[0] - x0)[mask]
    assert np.abs(got - lin).max() < 2e-3 * np.abs(lin).max()


def test_wscc9_linearisation_is_fast():
    from dgenv.sim.system import DynamicSystem

    system = DynamicSystem(load_case("wscc9"))
    ss.linearise(system)
    t0 = time.perf_counter()
    ss.linearise(system, richardson=True)
    assert time.perf_counter() - t0 < 0.5
    res = ss.linearise(system, richardson=True)
    assert res.fd_error is not None and res.fd_error < 1e-8


def test_simulator_point_equals_case_point_and_csv(tmp_path):
    a = ss.linearise("wscc9")
    b = ss.linearise(Simulator(load_case("wscc9"), record="none"))
    assert a.states == b.states and np.allclose(a.A, b.A, rtol=0, atol=1e-12)
    d = a.to_dict()
    assert d["n_states"] == 30 and len(d["modes"]) == 30 and d["modes"][0]["damping"] is None
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    path = tmp_path / "eig.csv"
    a.to_csv(path, top=2)
    lines = path.read_text().splitlines()
    assert lines[0].startswith("mode,real,imag,freq_hz,damping,zero,dominant") and len(lines) == 31


# ---------------------------------------------------------------------------------------------
# (d) equilibrium check


def test_perturbed_state_is_not_an_equilibrium():
    sim = Simulator(load_case("wscc9"), record="none")
    sim.x[0, 1, L.X_DELTA] += 0.05
    with pytest.raises(ss.NotAtEquilibriumError, match="not at an equilibrium.*check_equilibrium=False"):
        ss.linearise(sim)
    res = ss.linearise(sim, check_equilibrium=False)
    assert res.residual > 1e-3 and res.residual_state in res.states
    assert res.n == 30


# ---------------------------------------------------------------------------------------------
# PSS damping objective


def test_damping_for_pss_matches_single_linearisations():
    gens = ["MT1", "MT2", "MT3"]
    params = np.array([[1.0, 0.2, 0.05] * 3, [0.0, 0.2, 0.05] * 3, [5.0, 0.3, 0.1] * 3])
    band = (0.1, 5.0)                                          # the feeder's local modes are 3.5-4.3 Hz
    z = ss.damping_for_pss("ieee37_3mt", gens, params, fields=("KS", "T1", "T2"), freq_band=band)
    for row, zeta in zip(params, z):
        sim = Simulator(load_case("ieee37_3mt"), record="none")
        for g_i, g in enumerate(gens):
            for f_i, f in enumerate(("KS", "T1", "T2")):
                sim.set_param("IEEEST", f"PSS_{g}", f, row[3 * g_i + f_i])
        assert ss.linearise(sim).min_damping(band) == pytest.approx(zeta, abs=1e-9)
    assert z[0] > z[1]                                         # the shipped PSS adds damping


def test_linearise_batch_handles_different_state_sets():
    sim = Simulator(load_case("ieee37_3mt"), batch=3, record="none")
    sim.set_param("IEEEST", "PSS_MT2", "KS", 4.0, scenarios=[1])
    sim.set_param("IEEEST", "PSS_MT2", "T1", 0.0, scenarios=[2])
    sim.set_param("IEEEST", "PSS_MT2", "T2", 0.0, scenarios=[2])      # bypassed first lead-lag
    out = ss.linearise_batch(sim)
    assert [len(n) for _, n in out] == [48, 48, 47]
    assert "IEEEST PSS_MT2 ll1" not in out[2][1]
    for b, (a, names) in enumerate(out):
        single = ss.linearise(sim, scenario=b)
        assert single.states == names and np.array_equal(single.A, a)
    assert not np.allclose(out[0][0], out[1][0])


def test_pss_objective_on_wscc9_with_added_stabilisers():
    gens = ["G1", "G2", "G3"]
    case = ss.with_ieeest("wscc9", gens, T1=0.2, T2=0.05, T3=0.2, T4=0.05, T5=5.0, T6=5.0)
    obj = ss.PssDampingObjective(case, gens, fields=("KS",))
    z = obj(np.array([[0.0] * 3, [10.0] * 3]))
    assert z[0] == pytest.approx(ss.linearise("wscc9").min_damping(), abs=1e-9)   # KS = 0: no effect
    assert z[1] > z[0] + 0.02
    assert obj.simulator(2) is obj.simulator(2)                # one Simulator reused per batch size


# ---------------------------------------------------------------------------------------------
# (e) bad input


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="^case: unknown case 'no_such_case'"):
        ss.linearise("no_such_case")
    with pytest.raises(ValueError, match="^params: expected shape"):
        ss.damping_for_pss("ieee37_3mt", ["MT1"], np.zeros((4, 3)), fields=("KS", "T1"))
    with pytest.raises(ValueError, match="^gens: no machine 'G9'"):
        ss.damping_for_pss("ieee37_3mt", ["G9"], np.ones((2, 1)), fields=("KS",))
    with pytest.raises(ValueError, match="^gens: machine 'G1' has no stabiliser"):
        ss.damping_for_pss("wscc9", ["G1"], np.ones((2, 1)), fields=("KS",))
    with pytest.raises(ValueError, match="^fields: IEEEST has no field 'K'"):
        ss.damping_for_pss("ieee37_3mt", ["MT1"], np.ones((2, 1)), fields=("K",))
    with pytest.raises(ValueError, match="^freq_band"):
        ss.min_damping_ratio(np.eye(2), (3.0, 1.0))
    with pytest.raises(ValueError, match="^scenario"):
        ss.linearise(Simulator(load_case("wscc9"), record="none"), scenario=3)
    with pytest.raises(ValueError, match="^step"):
        ss.linearise("wscc9", step=0.5)
    with pytest.raises(ValueError, match="T6"):
        ss.damping_for_pss("ieee37_3mt", ["MT1"], np.zeros((1, 1)), fields=("T6",))


def test_cli_subcommand(tmp_path, capsys):
    import argparse

    parser = argparse.ArgumentParser(prog="dgenv")
    ss.add_cli(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "modes.csv"
    args = parser.parse_args(["eig", "wscc9", "--csv", str(out), "--top", "2"])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "wscc9: 30 states" in text and "2 zero mode(s)" in text and "GENROU G3 delta" in text
    assert len(out.read_text().splitlines()) == 31
    with pytest.raises(ValueError, match="^--band"):
        args.func(parser.parse_args(["eig", "wscc9", "--band", "3"]))


def test_with_stabiliser_refuses_what_is_not_a_stabiliser():
    with pytest.raises(ValueError, match="^model: 'SEXS' is not a stabiliser model"):
        ss.with_stabiliser("wscc9", ["G1"], "SEXS")
    with pytest.raises(ValueError, match="^fields: IEEEST has no field 'K'"):
        ss.with_stabiliser("wscc9", ["G1"], K=1.0)
    case = ss.with_stabiliser("wscc9", ["G1", "G2"], KS=2.0)
    assert [r["avr"] for r in case.records("IEEEST")] == [r["idx"] for r in case.records("EXST1")][:2]
    with pytest.raises(ValueError, match="^gens: machine 'G1' already has a stabiliser"):
        ss.with_stabiliser(case, ["G1"])
