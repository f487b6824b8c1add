"""Interface tests of the environments: PettingZoo and Gymnasium API checks, spaces, masks,
errors on bad actions, long random and adversarial runs, settings files."""

import importlib
import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import dgenv.envs
from dgenv.envs import aens_v0, ieee37_2mt_v0, ieee37_3mt_v0, ieee37_mt_sofc_v0  # noqa: F401
from dgenv.envs.vector import DGVectorEnv
from dgenv.scenarios import Scenario, fault

# every v0 task, the tasks a profile alone adds included
MODULES = [importlib.import_module(f"dgenv.envs.{info.name}") for info in dgenv.envs.ENVS.values()]
AGENTS = {"ieee37_2mt_v0": ["MT1", "MT2"], "ieee37_3mt_v0": ["MT1", "MT2", "MT3"],
          "ieee37_3mt_ends_v0": ["MT1", "MT2", "MT3"], "ieee37_mt_sofc_v0": ["MT1", "FC1"],
          "aens_v0": ["G_P", "G_S"]}


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*agents to be named.*")
        warnings.filterwarnings("ignore", message=".*different observation space sizes.*")
        warnings.filterwarnings("ignore", message=".*Observations are different shapes.*")
        yield


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__.split(".")[-1])
def test_pettingzoo_parallel_api_and_metadata(mod):
    env = mod.parallel_env()
    name = mod.__name__.split(".")[-1]
    assert mod.metadata["name"] == env.metadata["name"] == name
    assert mod.metadata["is_parallelizable"] is True and "rgb_array" in mod.metadata["render_modes"]
    assert env.possible_agents == AGENTS[name]          # the case's DG ids; AENS motors are no agents
    parallel_api_test(env, num_cycles=200)


def test_pettingzoo_aec_api_and_seeds():
    api_test(ieee37_3mt_v0.env(), num_cycles=200)
    api_test(ieee37_mt_sofc_v0.env(action_mode="continuous", allow_reconnect=True, emergency_obs=True),
             num_cycles=200)
    parallel_seed_test(lambda: ieee37_3mt_v0.parallel_env(), num_cycles=200)
    parallel_seed_test(lambda: aens_v0.parallel_env(action_mode="continuous"), num_cycles=100)
    seed_test(lambda: ieee37_2mt_v0.env(), num_cycles=100)


def test_parallel_api_other_options():
    parallel_api_test(ieee37_2mt_v0.parallel_env(agent_death=False, emergency_obs=True), num_cycles=200)
    parallel_api_test(ieee37_mt_sofc_v0.parallel_env(allow_reconnect=True, control_interval=0.04, horizon=2.0,
                                                     obs_window=8, obs_sample_period=0.01), num_cycles=100)


def test_spaces_channels_and_masks():
    env = ieee37_3mt_v0.parallel_env(emergency_obs=True)
    obs, infos = env.reset(seed=3)
    for a in env.agents:
        assert obs[a].dtype == np.float32 and obs[a].shape == env.observation_space(a).shape
        assert len(env.observation_channels(a)) == obs[a].size
        assert env.observation_space(a).contains(obs[a])
        assert env.action_space(a) == gym.spaces.Discrete(7)         # keep, 5 settings, disconnect
        mask = infos[a]["action_mask"]
        assert mask.dtype == np.int8 and mask.tolist() == [1, 1, 1, 1, 1, 1, 1]
        assert len(env.setting_names(a)) == 5
    ch = env.observation_channels("MT1")
    assert ch[:2] == ["vt[0]", "vt[1]"] and ch[-3:] == ["les[MT2]", "les[MT3]", "ges"]
    assert env.state().shape == env.state_space.shape
    assert len(env.core.spec.state_names()) == env.state_space.shape[0]
    # after a disconnection the agent leaves; with agent_death=False it stays, masked to "keep"
    obs, rew, term, trunc, infos = env.step({"MT1": 6, "MT2": 0, "MT3": 0})
    assert term["MT1"] and "MT1" not in env.agents and infos["MT2"]["les"] is False and infos["MT1"]["les"]
    env2 = ieee37_3mt_v0.parallel_env(agent_death=False)
    env2.reset(seed=3)
    _, _, term, _, infos = env2.step({"MT1": 6, "MT2": 0, "MT3": 0})
    assert not term["MT1"] and "MT1" in env2.agents
    assert infos["MT1"]["action_mask"].tolist() == [1, 0, 0, 0, 0, 0, 0]
    assert infos["MT2"]["action_mask"].tolist() == [1, 1, 1, 1, 1, 1, 1]


def test_reconnect_action_space_and_mask():
    env = ieee37_mt_sofc_v0.parallel_env(allow_reconnect=True, reconnect_delay=0.04)
    env.reset(seed=0, options={"scenario": 1})
    assert env.action_space("FC1") == gym.spaces.Discrete(8)
    _, _, term, _, infos = env.step({"MT1": 0, "FC1": 6})
    assert not term["FC1"] and infos["FC1"]["connected"] is False
    assert infos["FC1"]["action_mask"][6] == 0                      # cannot disconnect again
    _, _, _, _, infos = env.step({"MT1": 0, "FC1": 0})
    assert infos["FC1"]["action_mask"][7] == 1                      # fuel cell: resynchronised reconnection
    _, _, _, _, infos = env.step({"MT1": 0, "FC1": 7})
    assert infos["FC1"]["connected"] is True and infos["FC1"]["les"] is False


@pytest.mark.parametrize("bad, match", [(7, "outside Discrete"), (-1, "outside Discrete"), (1.0, "integer"),
                                        (np.nan, "integer"), (True, "integer"), ("2", "integer")])
def test_bad_discrete_actions_raise(bad, match):
    env = ieee37_2mt_v0.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"MT1.*{match}|{match}.*"):
        env.step({"MT1": bad, "MT2": 0})


def test_bad_actions_raise_clear_errors():
    env = ieee37_2mt_v0.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action for live agent.*MT2"):
        env.step({"MT1": 0})
    with pytest.raises(ValueError, match="unknown agent.*MT9"):
        env.step({"MT1": 0, "MT2": 0, "MT9": 0})
    with pytest.raises(ValueError, match="expected a dict"):
        env.step([0, 0])
    cont = ieee37_mt_sofc_v0.parallel_env(action_mode="continuous")
    cont.reset(seed=0)
    ok = {"MT1": np.zeros(4), "FC1": np.zeros(5)}
    for agent, bad, match in (("MT1", np.array([0, np.nan, 0, 0]), "non-finite"),
                              ("FC1", np.full(5, 1.5), r"\[-1, 1\]"), ("MT1", np.zeros(5), "shape")):
        with pytest.raises(ValueError, match=f"{agent}.*{match}"):
            cont.step({**ok, agent: bad})
    with pytest.raises(TypeError, match="unknown environment option.*horizn"):
        ieee37_2mt_v0.parallel_env(horizn=3.0)
    with pytest.raises(ValueError, match="horizon"):
        ieee37_2mt_v0.parallel_env(horizon=0.05, control_interval=0.02)
    with pytest.raises(ValueError, match="action_mode"):
        ieee37_2mt_v0.parallel_env(action_mode="discreet")
    with pytest.raises(ValueError, match="case is 'aens'"):
        ieee37_2mt_v0.parallel_env(scenarios=[Scenario("x", "aens")])
    vec = DGVectorEnv("ieee37_2mt", num_envs=3)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 2), dtype=int))
    with pytest.raises(ValueError, match=r"actions\[1, 0\] = 9"):
        vec.step(np.array([[0, 0], [9, 0], [0, 0]]))


def test_gymnasium_registration_and_checker():
    from gymnasium.utils.env_checker import check_env

    for gid in ("dgenv/IEEE37-2MT-v0", "dgenv/IEEE37-3MT-v0", "dgenv/IEEE37-MT-SOFC-v0", "dgenv/AENS-v0"):
        assert gid in gym.registry
    env = gym.make("dgenv/IEEE37-3MT-v0")
    check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.action_space, gym.spaces.MultiDiscrete)
    env = gym.make("dgenv/AENS-v0", action_mode="continuous", render_mode="rgb_array")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs) and info["verdict"] == "running"


def test_vector_env_next_step_autoreset():
    vec = gym.make_vec("dgenv/IEEE37-2MT-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = vec.reset(seed=0)
    assert obs.shape == (4,) + vec.single_observation_space.shape and obs.dtype == np.float32
    disconnect_all = np.full((4, 2), 6)
    obs, rew, term, trunc, info = vec.step(disconnect_all)
    assert term.all() and not trunc.any() and (info["verdict"] == "all DGs disconnected").all()
    obs, rew, term, trunc, info = vec.step(disconnect_all)       # ignored: this step resets
    assert not term.any() and (rew == 0).all() and (info["t"] == 0).all() and info["connected"].all()


def test_thousands_of_random_and_adversarial_episodes():
    rng = np.random.default_rng(0)
    for case, mode in (("ieee37_3mt", "discrete"), ("aens", "continuous")):
        vec = DGVectorEnv(case, num_envs=64, action_mode=mode)
        vec.reset(seed=1)
        vec.action_space.seed(1)
        ended = 0
        k = 0
        while ended < 1000:
            if mode == "discrete":
                act = vec.action_space.sample()
            else:                                   # adversarial: the parameter bounds, breaker flapping
                act = rng.choice([-1.0, 1.0], size=vec.action_space.shape)
            obs, rew, term, trunc, info = vec.step(act)
            assert np.isfinite(obs).all() and np.abs(obs).max() <= 10.0 and np.isfinite(rew).all()
            ended += int((term | trunc).sum())
            k += 1
        assert k < 400
    env = ieee37_2mt_v0.parallel_env(allow_reconnect=True, reconnect_delay=0.0)
    for ep in range(40):                             # flip every agent's breaker at every step
        obs, infos = env.reset(seed=ep)
        while env.agents:
            acts = {a: (6 if infos[a]["connected"] else 7) for a in env.agents}
            obs, rew, term, trunc, infos = env.step(acts)
            assert all(np.isfinite(o).all() for o in obs.values()) and all(np.isfinite(r) for r in rew.values())


def test_settings_files(tmp_path):
    env = ieee37_3mt_v0.parallel_env()
    table = env.core.table
    path = tmp_path / "settings.json"
    doc = table.to_dict()
    doc["agents"]["MT2"][4] = {"name": "tuned", "IEEEST": {"Ks": 1.5, "gamma": 3.0, "sigma": 8.0}}
    path.write_text(json.dumps(doc))
    env2 = ieee37_3mt_v0.parallel_env(settings=str(path))
    assert env2.setting_names("MT2")[4] == "tuned"
    np.testing.assert_array_equal(env2.core.table.rows["MT1"], table.rows["MT1"])
    doc["agents"]["MT2"][4] = {"name": "bad", "IEEEST": {"T9": 1.0}}
    with pytest.raises(ValueError, match=r"settings\['MT2'\]\['bad'\].*no field 'T9'"):
        ieee37_3mt_v0.parallel_env(settings=doc)
    doc["agents"].pop("MT3")
    with pytest.raises(ValueError, match="missing \\['MT3'\\]"):
        ieee37_3mt_v0.parallel_env(settings=doc)
    design = {"format": "dgenv-design", "case": "ieee37_3mt",
              "settings": {"IEEEST": {"PSS_MT1": {"KS": 2.0, "T1": 0.3, "T2": 0.05, "u": 1.0}}}}
    env3 = ieee37_3mt_v0.parallel_env(settings=design)
    assert env3.action_space("MT1").n == 8 and env3.setting_names("MT1")[-1] == "GPSO design"
    assert env3.setting_names("MT2")[-1] == "case setting"


def test_scenario_options_and_lists():
    scn = Scenario("mine", "ieee37_2mt", (fault(30, 31, 0.1, 0.2),), load_scale=0.9)
    env = ieee37_2mt_v0.parallel_env(scenarios=[scn.to_dict()])
    _, infos = env.reset(seed=0)
    assert infos["MT1"]["scenario"] == scn and env.scenario.id == "mine"
    env = ieee37_2mt_v0.parallel_env()
    _, infos = env.reset(options={"scenario": "ieee37_2mt/default/10-11-50ms-keep"})
    assert env.scenario.id == "ieee37_2mt/default/10-11-50ms-keep"
    with pytest.raises(ValueError, match="no scenario 'nope'"):
        env.reset(options={"scenario": "nope"})
    assert dgenv.envs.make_parallel("dgenv/AENS-v0").possible_agents == ["G_P", "G_S"]


def test_render_rgb_array_and_play_gif(tmp_path):
    import argparse

    from PIL import Image

    from dgenv.envs.play import add_cli, play

    env = ieee37_3mt_v0.parallel_env(render_mode="rgb_array")
    env.reset(options={"scenario": "ieee37_3mt/default/4-5-100ms-trip"})
    first = env.render()
    for _ in range(6):
        env.step({a: 0 for a in env.agents})
    faulted = env.render()
    assert first.shape == (360, 720, 3) and first.dtype == np.uint8 and not np.array_equal(first, faulted)
    env.close()
    with pytest.warns(UserWarning, match="render_mode"):
        assert ieee37_3mt_v0.parallel_env().render() is None      # no render mode: a warning, no frame
    out = tmp_path / "ep.gif"
    summary = play("ieee37_2mt_v0", policy="setting:0", scenario="0", out=str(out), every=25)
    with Image.open(out) as gif:
        assert gif.n_frames == summary["frames"] >= 3
    assert summary["scenario"] == "ieee37_2mt/default/30-31-100ms-trip" and summary["verdict"] == "stable"
    with pytest.raises(ValueError, match="--policy"):
        play("ieee37_2mt_v0", policy="nonsense", out=str(out))
    parser = argparse.ArgumentParser()
    add_cli(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["play", "aens_v0", "--policy", "random", "--scenario", "aens/default/3-4-20ms-keep",
                              "--out", str(out)])
    assert args.func(args) == 0 and out.exists()


def test_env_bench_reports_rates():
    from dgenv.speed.environments import env_bench

    r = env_bench(quick=True, cases=("ieee37_mt_sofc",), num_envs=8)
    json.dumps(r)
    assert r["single"]["ieee37_mt_sofc"]["steps_per_s"] > 0
    assert r["batched"]["ieee37_mt_sofc"]["num_envs"] == 8 and r["batched"]["ieee37_mt_sofc"]["env_steps_per_s"] > 0
    assert set(r["meets_targets"]["ieee37_mt_sofc"]) == {"single", "batched"}
    assert r["batched"]["ieee37_mt_sofc"]["warmup_steps"] == 20                  # as long as the measurement
    assert r["batched"]["ieee37_mt_sofc"]["warmup_env_steps_per_s_cpu"] > 0
