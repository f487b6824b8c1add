"""The environments against the simulator: rewards are the J_LCA increments, a disconnection
trips the DG, a setting writes the stabiliser, episodes are reproducible, failures are flagged."""

import math

import numpy as np
import pytest

from dgenv.envs import aens_v0, core_kernels, ieee37_2mt_v0, ieee37_3mt_v0, ieee37_mt_sofc_v0
from dgenv.envs.reward import envelope
from dgenv.envs.vector import DGVectorEnv
from dgenv.scenarios import Scenario, fault
from dgenv.sim import layout as L
from dgenv.sim.engine import Simulator
from dgenv.sim.models.ieeest import from_ks_gamma_sigma

NO_PENALTY = dict(w_disconnect=0.0, w_voltage=0.0, w_instability=0.0, w_offline=0.0)


def _run(env, policy, seed=0, options=None):
    """Play one episode; return (list of obs dicts, list of reward dicts, last infos)."""
    obs, infos = env.reset(seed=seed, options=options)
    all_obs, all_rew = [obs], []
    k = 0
    while env.agents:
        obs, rew, term, trunc, infos = env.step(policy(k, env, infos))
        all_obs.append(obs)
        all_rew.append(rew)
        k += 1
    return all_obs, all_rew, infos


def test_rewards_are_the_jlca_increments_of_the_engine():
    env = ieee37_3mt_v0.parallel_env(**NO_PENALTY)
    env.reset(options={"scenario": "ieee37_3mt/default/4-5-100ms-keep"})
    sim = env.core.entry[0].sim
    slots = env.core.machine_slots
    j_prev = np.zeros(3)
    rng = np.random.default_rng(1)
    while env.agents:
        acts = {a: int(rng.integers(0, 6)) if rng.random() < 0.2 else 0 for a in env.agents}
        _, rew, _, _, infos = env.step(acts)
        j = sim.j_speed[0, slots].copy()
        np.testing.assert_allclose([rew[a] for a in env.possible_agents], -1e4 * (j - j_prev), rtol=1e-12, atol=0)
        np.testing.assert_allclose([infos[a]["j_lca"] for a in env.possible_agents], j, rtol=1e-12)
        j_prev = j
    assert infos["MT1"]["verdict"] == "stable" and j.min() > 0


def test_jlca_equals_an_independent_simulation():
    env = ieee37_3mt_v0.parallel_env()
    scn = env.scenarios[3]                               # 4-5, 100 ms, keep
    _, _, infos = _run(env, lambda k, e, i: {a: 0 for a in e.agents}, options={"scenario": scn.id})
    sim = Simulator(scn.system(), dt=env.core.entry[0].sim.dt, record="none")
    sim.add_events(scn.sim_events(sim.system.net))
    sim.advance(5.0)
    np.testing.assert_allclose([infos[a]["j_lca"] for a in env.possible_agents], sim.j_speed[0, :3], rtol=1e-10)


def test_disconnect_trips_the_dg_and_its_power_goes_to_zero():
    env = ieee37_2mt_v0.parallel_env()
    scn = env.scenarios[1]                               # 30-31, 100 ms, keep
    env.reset(options={"scenario": scn.id})
    for _ in range(20):
        env.step({"MT1": 0, "MT2": 0})
    obs, rew, term, trunc, infos = env.step({"MT1": 6, "MT2": 0})
    W = env.cfg.obs_window
    assert term["MT1"] and not term["MT2"] and infos["MT1"]["connected"] is False and infos["MT1"]["les"]
    assert obs["MT1"][3 * W - 1] == 0.0 and obs["MT1"][4 * W - 1] == 0.0      # newest P and Q samples
    assert obs["MT1"][4 * W] == 0.0                                            # connection channel
    sim = env.core.entry[0].sim
    assert sim._cond[0].gen_on == (False, True)
    lost = env.cfg.horizon - 21 * env.cfg.control_interval   # the rest of the horizon, generation lost
    assert rew["MT1"] == pytest.approx(-1.0 - lost)      # w_disconnect + w_offline * lost; no J while tripped
    for _ in range(30):
        env.step({"MT2": 0})
    # the same trip in a plain Simulator gives MT2 the same electrical power
    ref = Simulator(scn.system(), dt=sim.dt, record="gens", record_every=4)
    ref.add_events(scn.sim_events(ref.system.net))
    ref.advance(0.4)                                     # 20 intervals, then the breaker opens
    ref.set_online("MT1", False)
    tr = ref.advance(0.62)
    assert tr.pe[0, -1, 0] == 0.0
    np.testing.assert_allclose(env.core.win[0, 1, 2, -1], tr.pe[0, -1, 1], rtol=1e-10)


def test_a_setting_action_writes_the_stabiliser():
    env = ieee37_3mt_v0.parallel_env()
    env.reset(seed=0)
    sim = env.core.entry[0].sim
    table = env.core.table
    env.step({"MT1": 1, "MT2": 3, "MT3": 0})              # MT1: setting 0 (off), MT2: setting 2
    assert sim.get_param("IEEEST", "PSS_MT1", "u")[0] == 0.0
    np.testing.assert_array_equal(sim.pss[0, 1], table.rows["MT2"][2])
    expected = from_ks_gamma_sigma(2.0, 4.0, 10.0, 5.0)
    for f in ("KS", "T1", "T2", "T3", "T4"):
        assert sim.get_param("IEEEST", "PSS_MT2", f)[0] == pytest.approx(expected[f])
    np.testing.assert_array_equal(sim.pss[0, 2], sim.system.pss[2])   # MT3 kept the case's PSS
    _, _, _, _, infos = env.step({"MT1": 0, "MT2": 0, "MT3": 0})
    assert [infos[a]["setting"] for a in env.possible_agents] == [0, 2, 1]


def test_continuous_actions_scale_into_the_bounds():
    env = ieee37_mt_sofc_v0.parallel_env(action_mode="continuous")
    env.reset(seed=0)
    sim = env.core.entry[0].sim
    env.step({"MT1": np.array([0.5, -0.5, 0.0, 0.0]), "FC1": np.array([-1.0, 1.0, 0.0, 0.2, 0.3])})
    ks, gamma, sigma = 0.0 + 0.75 * 20.0, 0.1 + 0.25 * 9.9, 1.0 + 0.5 * 11.0
    exp = from_ks_gamma_sigma(ks, gamma, sigma, 5.0)
    for f in ("KS", "T1", "T2", "T3", "T4"):
        assert sim.get_param("IEEEST", "PSS_MT1", f)[0] == pytest.approx(exp[f])
    fc = sim.system.gen_slot["FC1"]
    got = [sim.mach[0, fc, L.COLUMNS["SOFC"][f]] for f in ("kp_p", "ki_p", "kp_v", "ki_v")]
    np.testing.assert_allclose(got, [0.0, 10.0, 0.5, 0.2 + 0.6 * 9.8])
    obs, *_ = env.step({"MT1": np.array([0.5, -0.5, 0.0, 0.0]), "FC1": np.array([-1.0, 1.0, 0.0, 0.2, 0.3])})
    ch = env.observation_channels("MT1")
    np.testing.assert_allclose(obs["MT1"][ch.index("setting[0]"):ch.index("setting[2]") + 1], [0.5, -0.5, 0.0],
                               atol=1e-6)
    assert env.core.connected[0].all()                   # breaker channels 0 and 0.3: no change


def test_same_seed_same_episode_bit_for_bit():
    def policy(seed):
        rng = np.random.default_rng(seed)
        return lambda k, env, infos: {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"][:6])))
                                      for a in env.agents}

    runs = []
    env_a = ieee37_3mt_v0.parallel_env()
    for env in (env_a, ieee37_3mt_v0.parallel_env()):
        runs.append(_run(env, policy(5), seed=11))
    runs.append(_run(env_a, policy(5), seed=11))          # again, after the Simulator was reused
    for obs, rew, _ in runs[1:]:
        assert len(obs) == len(runs[0][0]) and rew == runs[0][1]
        for o, o0 in zip(obs, runs[0][0]):
            assert o.keys() == o0.keys() and all(np.array_equal(o[a], o0[a]) for a in o)


def test_vector_env_slots_match_single_episodes_across_operating_points():
    base = ieee37_2mt_v0.parallel_env().scenarios[1]
    other = Scenario("light", "ieee37_2mt", base.disturbances, load_scale=0.9)
    scns = [base, other]
    vec = DGVectorEnv("ieee37_2mt", num_envs=3, scenarios=scns)
    vec.reset(seed=2)
    drawn = list(vec.core.scenario)
    assert len(vec.core.sims) == len({s.operating_point for s in drawn})
    act = np.array([[0, 0], [3, 0], [0, 2]])
    vobs = [vec.core.state_obs()]
    for _ in range(30):
        obs, *_ = vec.step(act)
        vobs.append(obs)
    for b in range(3):
        env = ieee37_2mt_v0.parallel_env(scenarios=scns)
        env.reset(options={"scenario": drawn[b].id})
        sobs = [env.state()]
        for _ in range(30):
            env.step({"MT1": int(act[b, 0]), "MT2": int(act[b, 1])})
            sobs.append(env.state())
        np.testing.assert_array_equal(np.array(sobs), np.array(vobs)[:, b])


def test_an_episode_started_later_in_a_running_batch_replays_the_same():
    vec = DGVectorEnv("ieee37_3mt", num_envs=2, scenarios=[ieee37_3mt_v0.parallel_env().scenarios[3]])
    vec.reset(seed=0)
    keep = np.zeros((2, 3), dtype=int)
    first = [vec.core.state_obs()[0]]
    for k in range(12):
        act = keep.copy()
        if k == 3:
            act[1] = 6                                    # slot 1 ends its episode early
        obs, _, term, trunc, _ = vec.step(act)
        first.append(obs[0])
        if k == 4:
            later = [obs[1]]                              # slot 1 restarted at simulator time 0.1 s
        elif k > 4:
            later.append(obs[1])
    np.testing.assert_allclose(np.array(later), np.array(first[:len(later)]), rtol=1e-9, atol=1e-9)


def test_diverging_scenario_ends_flagged_with_finite_observations():
    env = aens_v0.parallel_env()
    obs_list, rew_list, infos = _run(env, lambda k, e, i: {a: 0 for a in e.agents},
                                     options={"scenario": "aens/default/1-2-100ms-keep"})
    assert infos["G_P"]["verdict"] == "diverged" and "rotor speed" in infos["G_P"]["detail"]
    assert all(np.isfinite(o[a]).all() for o in obs_list for a in o)
    assert all(math.isfinite(r) for rew in rew_list for r in rew.values())
    assert env.core.entry[0].sim.status[0] != 0


def test_loss_of_synchronism_and_voltage_collapse_terminate():
    scn = Scenario("long", "ieee37_3mt", (fault(4, 5, 0.1, 0.4, mode="keep"),))
    env = ieee37_3mt_v0.parallel_env(scenarios=[scn])
    env.reset(seed=0)
    while env.agents:
        _, rew, term, trunc, infos = env.step({a: 0 for a in env.agents})
    assert infos["MT1"]["verdict"] == "loss of synchronism" and infos["MT1"]["max_sep_deg"] > 180
    assert all(term.values()) and not any(trunc.values()) and rew["MT1"] < -10.0
    scn = Scenario("sag", "ieee37_3mt", (fault(4, 5, 0.1, 2.5, mode="keep", x=0.04),))
    env = ieee37_3mt_v0.parallel_env(scenarios=[scn])
    env.reset(seed=0)
    outside = 0.0
    while env.agents:
        _, rew, term, trunc, infos = env.step({a: 0 for a in env.agents})
        outside += infos["MT1"]["outside_envelope_s"]
    assert infos["MT1"]["verdict"] == "voltage collapse" and infos["MT1"]["t"] == pytest.approx(1.28)
    assert outside > 0.5


def test_islanded_feeder_frequency_ends_the_episode():
    env = ieee37_3mt_v0.parallel_env()
    _, _, infos = _run(env, lambda k, e, i: {a: 0 for a in e.agents},
                       options={"scenario": "ieee37_3mt/default/1-2-100ms-trip"})
    assert infos["MT1"]["verdict"] == "frequency out of range" and infos["MT1"]["t"] < 2.0
    env = ieee37_3mt_v0.parallel_env(f_limits_hz=None)
    _, _, infos = _run(env, lambda k, e, i: {a: 0 for a in e.agents},
                       options={"scenario": "ieee37_3mt/default/1-2-100ms-trip"})
    assert infos["MT1"]["verdict"] != "frequency out of range"


def test_ride_through_envelope_category_ii():
    under_v, under_t, over_v, over_t = envelope()
    period = 0.02

    def first_outside(v, seconds):
        under, over = np.zeros(under_v.size), np.zeros(over_v.size)
        for k in range(int(round(seconds / period))):
            if core_kernels.ride_through_sample(v, True, under, over, under_v, under_t, over_v, over_t, period):
                return (k + 1) * period
        return None

    assert first_outside(0.2, 1.0) == pytest.approx(0.18)     # < 0.45 pu: 0.16 s
    assert first_outside(0.5, 1.0) == pytest.approx(0.34)     # 0.45-0.65 pu: 0.32 s
    assert 4.74 < first_outside(0.85, 6.0) <= 4.84            # 0.65-0.88 pu: 3 + 8.7 (V - 0.65) s
    assert first_outside(0.9, 20.0) is None and first_outside(1.05, 20.0) is None
    assert first_outside(1.16, 2.0) == pytest.approx(0.52)    # > 1.15 pu: 0.5 s
    assert first_outside(1.3, 1.0) == pytest.approx(0.18)     # > 1.20 pu: 0.16 s
    under, over = np.zeros(under_v.size), np.zeros(over_v.size)
    assert not any(core_kernels.ride_through_sample(0.0, False, under, over, under_v, under_t, over_v, over_t, period)
                   for _ in range(100))                       # a disconnected DG is not assessed


def test_fuel_cell_reconnects_resynchronised():
    env = ieee37_mt_sofc_v0.parallel_env(allow_reconnect=True, scenarios=[ieee37_mt_sofc_v0.parallel_env()
                                                                          .scenarios[1]])
    obs, infos = env.reset(seed=0)
    p0 = env.core.win[0, 1, 2, -1]
    for k in range(250):
        if k == 5:
            acts = {"MT1": 0, "FC1": 6}                      # open at the fault (0.10 s)
        elif k == 15:
            acts = {"MT1": 0, "FC1": 7}                      # close after clearing (0.30 s)
        else:
            acts = {"MT1": 0, "FC1": 0}
        obs, rew, term, trunc, infos = env.step(acts)
        if k == 10:
            assert infos["FC1"]["connected"] is False and infos["FC1"]["les"] and rew["FC1"] < 0
    assert infos["FC1"]["verdict"] == "stable" and infos["FC1"]["connected"] and not infos["FC1"]["les"]
    assert env.core.win[0, 1, 2, -1] == pytest.approx(p0, rel=0.02)


def test_engine_support_for_the_environments():
    """Simulator.reset / park / advance(keep=False) / parallel=False (engine changes for the envs)."""
    scn = ieee37_3mt_v0.parallel_env().scenarios[3]
    system = scn.system()
    runs = []
    for parallel in (True, False):
        sim = Simulator(system, batch=3, record="gens", parallel=parallel)
        sim.add_events(scn.sim_events(system.net), scenarios=[1])
        sim.set_param("IEEEST", "PSS_MT1", "KS", 2.0, scenarios=[2])
        runs.append((sim.run(1.0).delta, sim.j_speed.copy()))
    assert all(np.array_equal(a, b) for a, b in zip(*runs))             # serial kernel = parallel kernel
    sim = Simulator(system, batch=3, record="gens", parallel=False)
    sim.add_events(scn.sim_events(system.net))
    first = sim.run(0.5)
    pools = len(sim._pool)
    sim.reset()
    assert sim.t == 0.0 and not sim.j_speed.any() and np.array_equal(sim.x[0], system.x0)
    sim.add_events(scn.sim_events(system.net))
    again = sim.run(0.5)
    assert np.array_equal(first.delta, again.delta) and len(sim._pool) == pools   # conditions memoised
    sim.set_param("IEEEST", "PSS_MT1", "KS", 3.0, scenarios=[2])
    sim.park([1])
    x1 = sim.x[1].copy()
    chunk = sim.advance(0.1, keep=False)
    assert np.isnan(chunk.delta[1]).all() and np.array_equal(sim.x[1], x1) and sim.status[1] == -1
    assert sim.trajectory().t[-1] == pytest.approx(0.5)                   # keep=False: not in the history
    sim.reset([1, 2])
    assert sim.t == pytest.approx(0.6) and (sim.status == 0).all()
    assert sim.get_param("IEEEST", "PSS_MT1", "KS")[2] == system.pss[0, L.COLUMNS["IEEEST"]["KS"]]
    assert np.array_equal(sim.x[2], system.x0) and not np.array_equal(sim.x[0], system.x0)


def test_microturbine_reconnection_needs_synchronism():
    env = ieee37_2mt_v0.parallel_env(allow_reconnect=True, reconnect_delay=0.0)
    env.reset(options={"scenario": "ieee37_2mt/default/30-31-100ms-keep"})
    env.step({"MT1": 6, "MT2": 0})
    for _ in range(20):
        _, rew, _, _, infos = env.step({"MT1": 0, "MT2": 0})
        slip_hz = abs(env.core.win[0, 0, 1, -1] - 1.0) * 60.0
        if slip_hz > 0.3:                               # IEEE 1547 Table 5: at most 0.3 Hz of slip
            assert infos["MT1"]["action_mask"][7] == 0
        assert rew["MT1"] == pytest.approx(-0.02)       # w_offline * T while disconnected
    # the tripped unit overspeeds (full-load rejection; its speed mode brings it back only after
    # about a minute, dgenv/sim/models/lfpi.py): no synchronism, no reconnection
    assert slip_hz > 0.3 and infos["MT1"]["action_mask"][7] == 0
    _, _, _, _, infos = env.step({"MT1": 7, "MT2": 0})
    assert infos["MT1"]["invalid_action"] and not infos["MT1"]["connected"]


def test_tripping_the_ships_last_generator_is_a_blackout():
    """Without an infinite bus the last DG's disconnection fails the episode (voltage collapse)."""
    from dgenv.envs import aens_v0, ieee37_2mt_v0

    env = aens_v0.parallel_env()
    env.reset(seed=0)
    a, b = env.possible_agents
    trip = env.action_space(a).n - 1
    _, rew, term, _, infos = env.step({a: trip, b: 0})
    assert term[a] and not term[b] and infos[b]["verdict"] == "running"      # one generator left
    _, rew, term, _, infos = env.step({b: trip})
    assert term[b] and infos[b]["verdict"] == "voltage collapse"
    w = env.core.cfg.weights
    assert rew[b] <= -(w.w_disconnect + w.w_instability)
    feeder = ieee37_2mt_v0.parallel_env()                                     # the substation carries on
    feeder.reset(seed=0)
    _, rew, term, _, infos = feeder.step({ag: 6 for ag in feeder.possible_agents})
    assert all(term.values()) and infos["MT1"]["verdict"] == "all DGs disconnected"
    assert rew["MT1"] > -10.0


def test_the_ships_speed_weight_is_its_own_and_an_explicit_one_wins():
    from dgenv.envs import aens_v0, ieee37_3mt_v0

    assert aens_v0.parallel_env().core.cfg.weights.w_speed == 200.0
    assert ieee37_3mt_v0.parallel_env().core.cfg.weights.w_speed == 1e4
    assert aens_v0.parallel_env(w_speed=5e3).core.cfg.weights.w_speed == 5e3
    with pytest.raises(ValueError, match="w_speed"):
        aens_v0.parallel_env(w_speed=-1.0)


def _sums(env, policy, options=None):
    """Play one episode; return (per-agent reward sums, per-agent reward of the last step, infos)."""
    _, rew_list, infos = _run(env, policy, options=options)
    total = {a: sum(r.get(a, 0.0) for r in rew_list) for a in env.possible_agents}
    return total, rew_list[-1], infos


def test_failure_shared_charges_a_failure_to_the_agents_that_tripped_before_it():
    """One DG trips at the first interval, the rest lose synchronism later: by default only the
    connected ones pay ``w_instability``; with ``failure_shared`` the tripped one pays it too."""
    scn = Scenario("long", "ieee37_3mt", (fault(4, 5, 0.1, 0.4, mode="keep"),))
    trip = 6                                          # Discrete(K + 2) with K = 5: K + 1 disconnects

    def policy(k, env, infos):
        return {a: (trip if (k == 0 and a == "MT1") else 0) for a in env.agents}

    base = ieee37_3mt_v0.parallel_env(scenarios=[scn], agent_death=False)
    shared = ieee37_3mt_v0.parallel_env(scenarios=[scn], agent_death=False, failure_shared=True)
    tot0, last0, inf0 = _sums(base, policy)
    tot1, last1, inf1 = _sums(shared, policy)
    w = base.core.cfg.weights.w_instability
    assert inf0["MT2"]["verdict"] == inf1["MT2"]["verdict"] == "loss of synchronism"
    assert inf0["MT1"]["t"] == inf1["MT1"]["t"] > 0.1 and not inf0["MT1"]["connected"]
    assert last0["MT1"] == 0.0 and last1["MT1"] == pytest.approx(-w)       # the tripped DG
    for a in ("MT2", "MT3"):                                                # the connected ones
        assert last0[a] <= -w and last1[a] == last0[a]
        assert tot1[a] == tot0[a]
    assert tot1["MT1"] == pytest.approx(tot0["MT1"] - w)
    # the ship: one generator trips, the other's later trip blacks the system out
    env0 = aens_v0.parallel_env(agent_death=False)
    env1 = aens_v0.parallel_env(agent_death=False, failure_shared=True)
    a, b = env0.possible_agents
    out = []
    for env in (env0, env1):
        env.reset(seed=0)
        env.step({a: trip, b: 0})
        _, rew, term, _, infos = env.step({a: 0, b: trip})
        assert all(term.values()) and infos[b]["verdict"] == "voltage collapse"
        out.append(rew)
    w = env0.core.cfg.weights.w_instability
    assert out[0][a] == 0.0 and out[1][a] == pytest.approx(-w)
    assert out[1][b] == out[0][b] <= -w
    # a stable episode is unchanged
    tot0, _, _ = _sums(ieee37_3mt_v0.parallel_env(agent_death=False), lambda k, e, i: {x: 0 for x in e.agents},
                       options={"scenario": 0})
    tot1, _, _ = _sums(ieee37_3mt_v0.parallel_env(agent_death=False, failure_shared=True),
                       lambda k, e, i: {x: 0 for x in e.agents}, options={"scenario": 0})
    assert tot0 == tot1


def test_failure_shared_needs_agents_that_stay():
    with pytest.raises(ValueError, match="failure_shared.*agent_death=False"):
        ieee37_3mt_v0.parallel_env(failure_shared=True)
    with pytest.raises(ValueError, match="failure_shared: must be True or False"):
        ieee37_3mt_v0.parallel_env(agent_death=False, failure_shared="yes")
    assert ieee37_3mt_v0.parallel_env().core.cfg.failure_shared is False
    assert ieee37_3mt_v0.parallel_env(allow_reconnect=True, failure_shared=True).core.cfg.failure_shared


def test_the_vector_env_uses_every_thread_by_default_with_the_same_results():
    import numba

    runs = []
    for threads in (None, 1):
        opts = {} if threads is None else {"num_threads": threads}
        vec = DGVectorEnv("ieee37_3mt", num_envs=6, scenarios="train", **opts)
        assert vec.cfg.num_threads == (numba.config.NUMBA_NUM_THREADS if threads is None else 1)
        obs, info = vec.reset(seed=4)
        rng = np.random.default_rng(0)
        seq = [obs]
        for _ in range(40):
            mask = info["action_mask"].reshape(6, vec.core.A, -1)
            obs, rew, term, trunc, info = vec.step((rng.random(mask.shape) * mask).argmax(-1))
            seq += [obs, rew, term, trunc]
        runs.append(seq)
    assert all(np.array_equal(a, b) for a, b in zip(*runs))
