"""The v1 tasks: PettingZoo and Gymnasium API checks, spaces and masks, the vector env, SB3 PPO,
and the cost reward against the episode cost of dgenv.envs.cost."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

from dgenv.envs import aens_v1, ieee37_2mt_v1, ieee37_3mt_v1, ieee37_mt_sofc_v1
from dgenv.envs.cost import episode_cost
from dgenv.envs.levers import N_FUEL, N_VREF
from dgenv.envs.v1 import DGVectorEnvV1
from dgenv.scenarios import Scenario, fault

MODULES = [ieee37_2mt_v1, ieee37_3mt_v1, ieee37_mt_sofc_v1, aens_v1]
IDS = ["dgenv/IEEE37-2MT-v1", "dgenv/IEEE37-3MT-v1", "dgenv/IEEE37-MT-SOFC-v1", "dgenv/AENS-v1"]
K = {"ieee37_2mt_v1": 8, "ieee37_3mt_v1": 5, "ieee37_mt_sofc_v1": 5, "aens_v1": 8}


def _name(mod):
    return mod.__name__.split(".")[-1]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*agents to be named.*")
        warnings.filterwarnings("ignore", message=".*different observation space sizes.*")
        warnings.filterwarnings("ignore", message=".*Observations are different shapes.*")
        warnings.filterwarnings("ignore", message=".*action spaces.*")
        yield


@pytest.mark.parametrize("mod", MODULES, ids=_name)
def test_parallel_api_spaces_and_masks(mod):
    env = mod.parallel_env()
    assert env.metadata["name"] == _name(mod)
    nbrk = 4 if mod is aens_v1 else 3
    for a in env.possible_agents:
        assert env.action_space(a).nvec.tolist() == [K[_name(mod)] + 1, N_FUEL, N_VREF, nbrk]
    obs, infos = env.reset(seed=0)
    a0 = env.possible_agents[0]
    masks = infos[a0]["action_mask"]
    assert [m.size for m in masks] == env.action_space(a0).nvec.tolist()
    assert all(m.dtype == np.int8 for m in masks)
    assert masks[3].tolist()[:3] == [1, 1, 0]          # connected: keep, disconnect; no reconnect
    names = env.observation_channels(a0)
    assert names[-3:-1] == ["fuel", "vref"] and len(names) == obs[a0].size
    parallel_api_test(env, num_cycles=60)


@pytest.mark.parametrize("mod", MODULES, ids=_name)
def test_aec_api(mod):
    api_test(mod.env(), num_cycles=40)
    if mod in (ieee37_mt_sofc_v1, aens_v1):
        api_test(mod.env(action_mode="continuous"), num_cycles=40)


@pytest.mark.parametrize("gid", IDS)
def test_gymnasium_check_env_and_vector(gid):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(gid)
    check_env(env.unwrapped, skip_render_check=True)
    A = len(env.unwrapped.agents)
    assert env.action_space.shape == (4 * A,)
    vec = gym.make_vec(gid, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(vec.unwrapped, DGVectorEnvV1)
    obs, info = vec.reset(seed=1)
    for _ in range(5):
        obs, rew, te, tr, info = vec.step(vec.action_space.sample())
        assert obs.shape == (3,) + env.observation_space.shape and np.isfinite(rew).all()
    assert info["action_mask"].shape == (3, int(env.unwrapped.core.nvec.sum()) * A)
    vec.close()


def test_continuous_views_and_bad_actions():
    env = gym.make("dgenv/IEEE37-MT-SOFC-v1", action_mode="continuous")
    assert env.action_space.shape == ((3 + 3) + (4 + 3),)           # MT: Ks gamma sigma; FC: 4 gains
    env.reset(seed=0)
    env.step(env.action_space.sample())
    par = ieee37_3mt_v1.parallel_env()
    par.reset(seed=0)
    with pytest.raises(ValueError, match="MT1"):
        par.step({"MT1": 0, "MT2": np.zeros(4, int), "MT3": np.zeros(4, int)})
    with pytest.raises(ValueError, match="component 1"):
        par.step({a: np.array([0, 9, 0, 0]) for a in par.agents})
    with pytest.raises(ValueError, match="reward_scale"):
        ieee37_3mt_v1.parallel_env(reward_scale=0)
    with pytest.raises(TypeError, match="w_speed"):
        ieee37_3mt_v1.parallel_env(w_speed=1.0)


def test_v1_defaults_differ_from_v0_only_where_documented():
    core = aens_v1.parallel_env().core
    assert core.cfg.allow_reconnect and not core.cfg.agent_death and core.iso_action >= 0
    assert core.table.names("G_P")[:2] == ["PSS off", "case PSS"] and core.K == 8
    assert all(n.startswith("GPSO") for n in core.table.names("G_P")[2:])
    rows = core.table.rows["G_P"][2:]
    assert len({tuple(r) for r in rows}) == len(rows)                  # distinct designs
    sofc = ieee37_mt_sofc_v1.parallel_env().core
    assert sofc.table.source == "default"                             # no database for this case
    assert not aens_v1.parallel_env(action_mode="continuous").core.cfg.isolate


@pytest.mark.parametrize("mod", MODULES, ids=_name)
def test_sb3_ppo_smoke(mod):
    sb3 = pytest.importorskip("stable_baselines3")
    ss = pytest.importorskip("supersuit")
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(0)
    vec = ss.pettingzoo_env_to_vec_env_v1(mod.parallel_env())
    vec = ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")
    model = sb3.PPO("MlpPolicy", vec, n_steps=64, batch_size=64, n_epochs=1, verbose=0, device="cpu")
    model.learn(total_timesteps=64 * vec.num_envs)
    action, _ = model.predict(vec.reset(), deterministic=True)
    assert action.shape == (vec.num_envs, 4)
    vec.close()


def _episode(env, scenario, act_for, tracker=None):
    """Run one episode; ``act_for(k, agent)`` gives the action; returns the returns, the last
    infos and the centralised rewards summed. ``tracker``: a ``dgenv.score.CostTracker`` of the
    env's core, fed alongside."""
    obs, infos = env.reset(seed=0, options={"scenario": scenario})
    if tracker is not None:
        tracker.start([0])
    ret = {a: 0.0 for a in env.possible_agents}
    joint = 0.0
    k = 0
    while env.agents:
        _, rew, _, _, infos = env.step({a: act_for(k, a) for a in env.agents})
        if tracker is not None:
            tracker.after_step([0])
        for a, r in rew.items():
            ret[a] += r
        joint += float(env.last_result.joint[0])
        k += 1
    return ret, infos, joint


@pytest.mark.parametrize("case, scn, actor", [
    # MT2 disconnects inside the ride-through region (a trip charge); MT3 runs back, all force the field
    ("ieee37_3mt", Scenario("t", "ieee37_3mt", (fault(4, 5, 0.1, 0.2, "keep"),)),
     lambda k, a: np.array([0, 2 if (k == 8 and a == "MT3") else 0, 4 if k == 6 else 0,
                            1 if (k == 10 and a == "MT2") else 0])),
    # MT1 trips at once and reconnects when the synchro-check lets it (the refund); the island
    # of a line-opening fault fails by its frequency (a failure on the feeder)
    ("ieee37_3mt", Scenario("f", "ieee37_3mt", (fault(4, 5, 0.1, 0.2, "trip"),)),
     lambda k, a: np.array([0, 0, 0, (1 if k == 2 else 2) if a == "MT1" else 0])),
    # the ship fails (a 100 ms fault beyond its CCT): a failure's losses and the blackout's load
    ("aens", Scenario("s", "aens", (fault(1, 2, 0.1, 0.2, "keep"),)), lambda k, a: np.zeros(4, int)),
])
def test_reward_sums_to_minus_the_episode_cost(case, scn, actor):
    from dgenv.envs.cost import case_weights
    from dgenv.score import CostTracker

    mod = {"ieee37_3mt": ieee37_3mt_v1, "aens": aens_v1}[case]
    env = mod.parallel_env()
    tracker = CostTracker(env.core)
    ret, infos, joint = _episode(env, scn, actor, tracker)
    core = env.core
    a0 = env.possible_agents[0]
    terms = infos[a0]["cost_terms"]
    cost = episode_cost(terms, case_weights(case, core.cfg.horizon))
    ref = tracker.terms(0)                                  # the benchmark's own accounting
    for k in ("e_gen_kwh", "e_ns_kwh", "j_lca", "j_cost_kwh", "rt_trip_kwh"):
        assert terms[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12), k
    assert cost == pytest.approx(ref["cost"], rel=1e-9) and cost > 0
    scale = core.reward_scale
    assert joint == pytest.approx(-cost / scale, rel=1e-9)
    own = np.array([infos[a]["own_cost"] for a in env.possible_agents])
    team = infos[a0]["team_cost"]
    assert own.sum() + team == pytest.approx(cost, rel=1e-9)
    for i, a in enumerate(env.possible_agents):
        assert ret[a] == pytest.approx(-(own[i] + team) / scale, rel=1e-9)
    p0 = core.ledger.p0[0]
    if scn.id == "t":                                       # one trip at t = 0.2 s inside the region
        i = env.possible_agents.index("MT2")
        kwh = p0[i] / 3.6
        assert terms["e_gen_kwh"] == pytest.approx(kwh * (5.0 - 0.2), rel=1e-9)
        assert terms["rt_trip_kwh"] == pytest.approx(kwh * 5.0, rel=1e-9)
        assert infos["MT2"]["verdict"] == "stable" and not infos["MT2"]["connected"]   # still in the episode
        assert ref["rt_trips"] == 1
    elif scn.id == "f":
        assert infos[a0]["verdict"] == "frequency out of range" and terms["e_ns_kwh"] > 0
    else:
        assert infos[a0]["verdict"] != "stable" and terms["e_ns_kwh"] > 0
        t_f = infos[a0]["t"]
        load = 0.1                                           # MW of the ship's PQ loads
        assert terms["e_ns_kwh"] == pytest.approx(load * (5.0 - t_f) / 3.6, rel=1e-6)
        assert terms["e_gen_kwh"] == pytest.approx(p0.sum() * (5.0 - t_f) / 3.6, rel=1e-9)


def test_vector_reward_is_the_joint_cost_reward():
    scn = Scenario("s", "aens", (fault(1, 2, 0.1, 0.2, "keep"),))
    vec = DGVectorEnvV1("aens", num_envs=2, scenarios=[scn])
    vec.reset(seed=0)
    total = np.zeros(2)
    done = np.zeros(2, dtype=bool)
    while not done.all():
        _, rew, te, tr, info = vec.step(np.zeros((2, 8), dtype=np.int64))
        total += np.where(done, 0.0, rew)
        done |= te | tr
    par = aens_v1.parallel_env(scenarios=[scn])
    _, _, joint = _episode(par, scn, lambda k, a: np.zeros(4, int))
    assert total == pytest.approx([joint, joint], rel=1e-9)


def test_compiled_trip_rule_equals_the_cost_module():
    from dgenv.envs import core_v1_kernels as kernels_v1
    from dgenv.envs.cost import F_RIDE_THROUGH_HZ, RIDE_THROUGH_V, V_CEASE, trip_permitted

    rng = np.random.default_rng(0)
    n, A = 400, 2
    v = rng.choice([0.3, 0.6, 0.8, 1.0, 1.15, 1.25, np.nan], size=(n, A))
    held = rng.choice([0.0, 0.5, 1.0, 10.0, 12.0, 20.0], size=(n, A, len(RIDE_THROUGH_V)))
    fn = np.array([60.0, 50.0])
    f = fn * rng.choice([0.94, 0.96, 1.0, 1.02, 1.04], size=(n, A))
    disc = np.ones((n, A), dtype=bool)
    own, e_gen, rt = np.zeros((n, A)), np.zeros(n), np.zeros(n)
    p0 = np.full((n, A), 0.36)
    kernels_v1.switching_charges(np.arange(n), disc, ~disc, np.zeros(n), v, f, fn, held, p0, 5.0, 1 / 3.6, 1.0, 5.0,
                                 V_CEASE, np.array(F_RIDE_THROUGH_HZ), np.array([r[2] for r in RIDE_THROUGH_V]),
                                 own, e_gen, rt)
    charged = own > 0.36 * 5.0 / 3.6 + 1e-12                      # the generation, plus a trip charge
    want = np.array([[trip_permitted(v[i, a], held[i, a], f[i, a], fn[a]) for a in range(A)] for i in range(n)])
    assert charged.tolist() == (~want).tolist() and 0 < want.mean() < 1
    assert e_gen == pytest.approx(np.full(n, 2 * 0.36 * 5.0 / 3.6))


def test_compiled_interval_charges_equal_the_cost_module():
    from dgenv.envs import core_v1_kernels as kernels_v1
    from dgenv.envs.cost import KWH_PER_MWS, RIDE_THROUGH_V, case_weights, j_cost_kwh, update_held

    rng = np.random.default_rng(1)
    n, A, W, new = 6, 3, 5, 2
    w = case_weights("ieee37_3mt", 5.0)
    win = np.ones((n, A, 4, W))
    win[:, :, 0, :] = rng.choice([0.3, 0.6, 0.8, 1.0, 1.15], size=(n, A, W))
    held = rng.choice([0.0, 0.5, 3.0], size=(n, A, len(RIDE_THROUGH_V)))
    conn = rng.random((n, A)) > 0.3
    j = rng.random((n, A)) * 1e-3
    p0 = rng.random((n, A)) * 0.2
    expect = held.copy()
    for r in range(W - new, W):
        update_held(expect, win[:, :, 0, r], 0.02)
    expect[~conn] = 0.0

    def z(*s):
        return np.zeros(s)

    own, team, ens, js, cs, jc = z(n, A), z(n), z(n), z(n), z(n), z(n, A)
    idx = np.arange(n)
    kernels_v1.charge_interval(idx, np.full(n, 0.5), j, p0, w.w_j, w.w_gen * w.rt_trip_s * KWH_PER_MWS, w.w_ens,
                               KWH_PER_MWS, 0.02, win, new, 0.02, np.array([r[0] for r in RIDE_THROUGH_V]),
                               np.array([r[1] == "below" for r in RIDE_THROUGH_V]), conn, held, jc, own, team, ens,
                               js, cs)
    assert held == pytest.approx(expect) and jc == pytest.approx(j_cost_kwh(j, p0, w))
    assert (jc < w.w_j * j).any() and own == pytest.approx(jc)         # some capped; increments from zero
    assert team == pytest.approx(w.w_ens * 0.5 * 0.02 / 3.6 * np.ones(n))


@pytest.mark.parametrize("policy, mode", [("keep", "discrete"), ("random", "discrete"), ("setting:2", "discrete"),
                                          ("keep", "continuous")])
def test_play_records_a_v1_episode(tmp_path, policy, mode):
    from dgenv.envs.play import play

    out = tmp_path / "ep.gif"
    r = play("aens_v1", policy, scenario=2, out=str(out), every=5, action_mode=mode, horizon=0.2)
    assert out.exists() and r["steps"] >= 1 and set(r["returns"]) == {"G_P", "G_S"}
    if policy != "random":
        assert r["verdict"] == "stable" and all(-1 < v <= 0 for v in r["returns"].values())


def test_centralised_masks_are_flat_in_both_versions():
    for gid, width in (("dgenv/IEEE37-3MT-v0", 3 * 7), ("dgenv/IEEE37-3MT-v1", 3 * (6 + 6 + 5 + 3))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)      # gymnasium: "v0 is out of date"
            env = gym.make(gid).unwrapped
        _, info = env.reset(seed=0)
        assert env.action_masks().shape == (width,) and info["action_mask"].shape == (width,)
        _, _, _, _, info = env.step(env.action_space.sample())
        assert info["action_mask"].shape == (width,) and info["action_mask"].dtype == np.int8


def test_core_step_takes_the_documented_arrays_and_rejects_others():
    from dgenv.envs.core_v1 import EpisodeCoreV1
    from dgenv.envs.v1 import make_config_v1

    cfg, scale = make_config_v1("ieee37_2mt", None, {})
    core = EpisodeCoreV1(cfg, 3, scale)
    core.reset_slots([0, 1, 2], [cfg.scenarios[0]] * 3)
    act = np.zeros((3, 2, 4), dtype=np.int64)
    act[1, 0] = [3, 5, 4, 0]                                        # slot 1, MT1: setting 2, floor, +0.15 pu
    res = core.step(np.arange(3), act)
    assert core.setting[1].tolist() == [2, 1] and core.fuel_target[1, 0] == core.floor[1, 0]
    assert core.vref_offset[1].tolist() == [0.15, 0.0] and res.joint.shape == (3,)
    with pytest.raises(ValueError, match="shape"):
        core.step(np.arange(3), np.zeros((3, 2), dtype=np.int64))
    with pytest.raises(ValueError, match="nvec"):
        core.step(np.arange(3), np.full((3, 2, 4), 9, dtype=np.int64))
