"""train/ppo_shared.py: a short parameter-shared PPO run writes its files, and its model runs in
the benchmark."""

import csv
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from train import ppo_shared

    out = tmp_path_factory.mktemp("ppo")
    argv = ["--env", "ieee37_3mt_v0", "--steps", "1500", "--seed", "1", "--n-envs", "2", "--eval-every", "1000",
            "--eval-n", "2", "--checkpoint-every", "1000", "--out", str(out), "--quiet"]
    return ppo_shared.main(argv), out, argv


def test_outputs(trained):
    meta, out, argv = trained
    for name in ("model.zip", "policy.json", "progress.csv", "eval.csv", "best_model.zip"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("*.zip"))
    side = json.loads((out / "policy.json").read_text())
    assert side == json.loads(json.dumps(meta, default=str))
    assert side["command"] == "python -m train.ppo_shared " + " ".join(argv)
    assert side["seed"] == 1 and side["steps"] == 1500 and side["num_timesteps"] >= 1500
    assert side["env_options"] == {"scenarios": "train", "agent_death": False, "action_mode": "discrete"}
    assert side["kind"] == "shared" and side["observation_shape"] == [27] and side["n_actions"] == 7
    with open(out / "progress.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and int(rows[-1]["time/total_timesteps"]) == side["num_timesteps"]
    with open(out / "eval.csv") as fh:
        ev = list(csv.DictReader(fh))
    assert int(ev[0]["timesteps"]) >= 1000 and int(ev[-1]["timesteps"]) == side["num_timesteps"]
    assert all(0.0 <= float(r["stable_share"]) <= 1.0 and int(r["episodes"]) == 2 for r in ev)


def test_bad_config_key(tmp_path):
    from train import ppo_shared

    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"stepz": 10}))
    with pytest.raises(ValueError, match="stepz"):
        ppo_shared.main(["--config", str(cfg), "--out", str(tmp_path / "o")])


def test_model_loads_and_runs_in_the_benchmark(trained):
    from stable_baselines3 import PPO

    from dgenv.policy_benchmark import run_benchmark

    _, out, _ = trained
    model = PPO.load(str(out / "model.zip"), device="cpu")
    obs = np.zeros((3, 27), dtype=np.float32)
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = PPO.load(str(out / "model.zip"), device="cpu").predict(obs, deterministic=True)
    assert (a1 == a2).all() and ((0 <= a1) & (a1 < 7)).all()
    name = f"ppo:{out / 'model.zip'}"
    res = run_benchmark("ieee37_3mt_v0", f"fixed-pss,{name}", "test", out / "bench", n=2, seed=0, progress=False)
    eps = [e for e in res["episodes"] if e["policy"] == name]
    assert [e["scenario"] for e in eps] == res["scenarios"] and all(e["decision_ms"] > 0 for e in eps)
    assert (out / "bench" / "benchmark.csv").is_file()


def test_the_disconnect_bias_lowers_the_initial_disconnect_probability():
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from train.ppo_shared import _bias_disconnect

    env = make_vec_env(lambda: gym.wrappers.TimeLimit(gym.make("CartPole-v1"), 10), n_envs=1)
    model = PPO("MlpPolicy", env, device="cpu", seed=0)
    obs = torch.zeros((1, 4))
    p0 = model.policy.get_distribution(obs).distribution.probs[0, 1].item()
    _bias_disconnect(model, 1, -5.0)
    p1 = model.policy.get_distribution(obs).distribution.probs[0, 1].item()
    assert p1 < p0 / 50                                   # e^-5 ~ 1/148 of the odds
    with pytest.raises(ValueError, match="disconnect-bias"):
        _bias_disconnect(model, 1, float("nan"))


def test_failure_shared_flag_reaches_the_environment(tmp_path):
    from train import ppo_shared

    argv = ["--env", "aens_v0", "--steps", "600", "--seed", "2", "--n-envs", "1", "--eval-every", "600",
            "--eval-n", "1", "--checkpoint-every", "600", "--failure-shared", "--out", str(tmp_path), "--quiet"]
    meta = ppo_shared.main(argv)
    assert meta["env_options"] == {"scenarios": "train", "agent_death": False, "action_mode": "discrete",
                                   "failure_shared": True}
    assert "--failure-shared" in meta["command"]


def test_isolate_flag_gives_the_policy_the_isolate_action(tmp_path):
    from train import ppo_shared

    argv = ["--env", "aens_v0", "--steps", "600", "--seed", "2", "--n-envs", "1", "--eval-every", "600",
            "--eval-n", "1", "--checkpoint-every", "600", "--isolate", "--out", str(tmp_path), "--quiet"]
    meta = ppo_shared.main(argv)
    assert meta["env_options"]["isolate"] is True
    assert meta["n_actions"] == 8                                   # keep, 5 settings, disconnect, isolate
