"""The ``allow_disconnect`` option (settings-only agents): masks, ignored disconnections, every
constructor, ``train/ppo_shared.py --no-disconnect`` and the benchmark honouring it."""

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest

import dgenv.envs  # noqa: F401  (registers the Gymnasium ids)
from dgenv.envs import ieee37_3mt_v0, make_parallel

K1 = 6                      # the disconnect action of the default table (K = 5)


def test_default_allows_disconnection():
    env = ieee37_3mt_v0.parallel_env(agent_death=False)
    assert env.core.cfg.allow_disconnect is True
    _, infos = env.reset(seed=0)
    assert all(infos[a]["action_mask"][K1] == 1 for a in env.agents)
    _, _, _, _, infos = env.step({"MT1": K1, "MT2": 0, "MT3": 0})
    assert infos["MT1"]["connected"] is False and infos["MT1"]["invalid_action"] is False


def test_disconnect_is_masked_ignored_and_flagged():
    env = make_parallel("ieee37_3mt_v0", allow_disconnect=False, agent_death=False)
    _, infos = env.reset(seed=0)
    for a in env.agents:
        assert infos[a]["action_mask"].tolist() == [1, 1, 1, 1, 1, 1, 0]
    env.step({"MT1": 3, "MT2": 0, "MT3": 0})                    # MT1 on setting 2
    _, _, term, _, infos = env.step({a: K1 for a in env.agents})
    assert not any(term.values()) and env.agents == ["MT1", "MT2", "MT3"]
    for a in env.agents:
        assert infos[a]["invalid_action"] is True and infos[a]["connected"] is True and infos[a]["les"] is False
        assert infos[a]["action_mask"][K1] == 0
    assert infos["MT1"]["setting"] == 2 and infos["MT2"]["setting"] == 1      # the setting in force is kept
    _, _, _, _, infos = env.step({a: 0 for a in env.agents})
    assert not any(infos[a]["invalid_action"] for a in env.agents)


def test_a_disconnecting_episode_is_the_keep_episode():
    """Disconnect at every interval with the option = keep at every interval (fixed PSS)."""
    def run(action):
        env = ieee37_3mt_v0.parallel_env(allow_disconnect=False, agent_death=False, horizon=0.6, scenarios="test")
        env.reset(seed=0, options={"scenario": 0})
        total = 0.0
        while env.agents:
            _, rew, _, _, infos = env.step({a: action for a in env.agents})
            total += sum(rew.values())
        return total, [infos[a]["j_lca"] for a in infos], infos["MT1"]["verdict"]

    assert run(K1) == run(0)


def test_continuous_breaker_channel_is_ignored():
    def step(**opts):
        env = ieee37_3mt_v0.parallel_env(action_mode="continuous", agent_death=False, **opts)
        env.reset(seed=0)
        x = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
        for v in x.values():
            v[-1] = 1.0                                           # breaker channel: open
        return env.step(x)[4]

    on = step(allow_disconnect=False)
    assert all(i["connected"] is True and i["invalid_action"] is False for i in on.values())
    assert all(i["connected"] is False for i in step().values())


def test_gymnasium_and_vector_envs_take_the_option():
    env = gym.make("dgenv/IEEE37-3MT-v0", allow_disconnect=False)
    env.reset(seed=0)
    masks = env.unwrapped.action_masks().reshape(3, -1)
    assert not masks[:, K1].any() and masks[:, :K1].all()
    vec = gym.make_vec("dgenv/IEEE37-2MT-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       allow_disconnect=False)
    _, info = vec.reset(seed=0)
    assert (info["action_mask"].reshape(3, 2, -1)[:, :, K1] == 0).all()
    _, _, term, _, info = vec.step(np.full((3, 2), K1))
    assert not term.any() and info["connected"].all() and info["invalid_action"].all()


@pytest.mark.parametrize("bad", ["no", 0, None])
def test_bad_value_names_the_field(bad):
    with pytest.raises(ValueError, match="allow_disconnect: must be True or False"):
        ieee37_3mt_v0.parallel_env(allow_disconnect=bad)


def test_no_disconnect_flag_and_the_benchmark_honours_it(tmp_path):
    """A policy biased to disconnect, trained with ``--no-disconnect``: recorded in policy.json,
    so the benchmark keeps every DG online; the same model without its sidecar trips."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    from dgenv.policies.learned.sb3 import load as load_learned
    from dgenv.policy_benchmark import run_benchmark
    from train import ppo_shared

    out = tmp_path / "settings"
    argv = ["--env", "ieee37_3mt_v0", "--steps", "600", "--seed", "2", "--n-envs", "1", "--eval-every", "600",
            "--eval-n", "1", "--checkpoint-every", "600", "--no-disconnect", "--disconnect-bias", "8",
            "--out", str(out), "--quiet"]
    meta = ppo_shared.main(argv)
    assert meta["env_options"]["allow_disconnect"] is False and meta["no_disconnect"] is True
    assert json.loads((out / "policy.json").read_text())["env_options"]["allow_disconnect"] is False
    assert meta["eval"]["final"]["online_share"] == 1.0
    assert load_learned(out / "model.zip").env_options == {"allow_disconnect": False}
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(out / "model.zip", bare / "model.zip")
    names = [f"ppo:{out / 'model.zip'}", f"ppo:{bare / 'model.zip'}"]
    res = run_benchmark("ieee37_3mt_v0", ",".join(names), "test", None, n=2, seed=0, progress=False)
    kept, tripped = ([e for e in res["episodes"] if e["policy"] == n] for n in names)
    assert all(e["online"] == e["n_dgs"] == 3 and e["les"] == 0 for e in kept)
    assert all(e["les"] > 0 for e in tripped)
