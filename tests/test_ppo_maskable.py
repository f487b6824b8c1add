"""train/ppo_maskable.py: tiny runs on a v0 and a v1 task write their files; the policy never
chooses a masked action, reloads to the same actions, runs in the benchmark and is refused on
another task."""

import csv
import json

import numpy as np
import pytest

pytest.importorskip("sb3_contrib")

CFG = {"ppo": {"n_steps": 32, "batch_size": 64, "n_epochs": 1}}


def _train(tmp_path_factory, env, extra=()):
    from train import ppo_maskable

    out = tmp_path_factory.mktemp(env)
    cfg = out / "cfg.json"
    cfg.write_text(json.dumps(CFG))
    argv = ["--env", env, "--steps", "150", "--seed", "2", "--n-envs", "1", "--eval-every", "100", "--eval-n", "1",
            "--config", str(cfg), "--out", str(out / "run"), "--quiet", *extra]
    return ppo_maskable.main(argv), out / "run", argv


@pytest.fixture(scope="module")
def v0(tmp_path_factory):
    return _train(tmp_path_factory, "ieee37_3mt_v0", ["--no-disconnect"])


@pytest.fixture(scope="module")
def v1(tmp_path_factory):
    return _train(tmp_path_factory, "aens_v1")


def test_outputs(v0):
    from dgenv.policies.learned.evaluation import EVAL_FIELDS

    meta, out, argv = v0
    for name in ("model.zip", "best_model.zip", "policy.json", "eval.csv", "progress.csv"):
        assert (out / name).is_file(), name
    side = json.loads((out / "policy.json").read_text())
    assert side == json.loads(json.dumps(meta, default=str))
    assert side["command"] == "python -m train.ppo_maskable " + " ".join(argv)
    assert side["algo"] == "MaskablePPO" and side["env"] == "ieee37_3mt_v0" and side["version"] == 0
    assert side["env_options"]["allow_disconnect"] is False and side["ppo"]["n_steps"] == 32
    assert side["num_timesteps"] >= 150 and side["agent_steps_per_s"] > 0 and "sb3_contrib" in side["versions"]
    with open(out / "eval.csv") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames) == EVAL_FIELDS
    assert int(rows[0]["agent_steps"]) >= 100 and int(rows[-1]["agent_steps"]) == side["num_timesteps"]
    best = min(rows, key=lambda r: (float(r["cost_mean"]), -float(r["secure_share"])))
    assert side["eval"]["best"]["agent_steps"] == int(best["agent_steps"])


def _episode_actions(pol, env, steps=12):
    obs, infos = env.reset(seed=1)
    pol.start(env, infos, 0)
    seen = []
    for _ in range(steps):
        act = pol(obs, infos)
        seen.append((act, {a: infos[a]["action_mask"] for a in act}))
        obs, _, _, _, infos = env.step(act)
        if not env.agents:
            break
    return seen


def test_masked_actions_are_never_chosen_v0(v0):
    from dgenv.envs import make_parallel
    from dgenv.policies.learned.maskable import load

    _, out, _ = v0
    pol = load(out / "model.zip", "maskable:x", "ieee37_3mt_v0")
    assert pol.env_options == {"allow_disconnect": False}
    env = make_parallel("ieee37_3mt_v0", allow_disconnect=False, agent_death=False, scenarios="val")
    disconnect = env.unwrapped.core.K + 1
    for act, masks in _episode_actions(pol, env):
        for a, x in act.items():
            assert masks[a][x] and x != disconnect, (a, x)


def test_masked_actions_are_never_chosen_v1_and_reload_is_identical(v1):
    from dgenv.envs import make_parallel
    from dgenv.policies.learned.maskable import load

    _, out, _ = v1
    env = make_parallel("aens_v1", agent_death=False, scenarios="val")
    first = _episode_actions(load(out / "model.zip", "maskable:a", "aens_v1"), env)
    again = _episode_actions(load(out / "model.zip", "maskable:b", "aens_v1"), env)
    assert len(first) == len(again) > 0
    for (act, masks), (act2, _) in zip(first, again):
        assert {a: x.tolist() for a, x in act.items()} == {a: x.tolist() for a, x in act2.items()}
        for a, x in act.items():
            assert x.shape == (4,) and all(m[int(c)] for m, c in zip(masks[a], x)), (a, x)


def test_benchmark_runs_it_and_refuses_another_task(v1):
    from dgenv.policy_benchmark import run_benchmark

    _, out, _ = v1
    name = f"maskable:{out / 'best_model.zip'}"
    res = run_benchmark("aens_v1", f"fixed-pss,{name}", "test", out / "bench", n=2, seed=0, progress=False)
    eps = [e for e in res["episodes"] if e["policy"] == name]
    assert [e["scenario"] for e in eps] == res["scenarios"]
    with pytest.raises(ValueError, match="policy.json field 'env' is 'aens_v1'"):
        run_benchmark("aens_v0", name, "test", None, n=1, seed=0, progress=False)


def test_missing_and_truncated_files_are_one_line_errors(v1, tmp_path):
    from dgenv.policies.learned.maskable import load

    _, out, _ = v1
    with pytest.raises(ValueError, match="no model file") as exc:
        load(tmp_path / "nope.zip", "maskable:nope", "aens_v1")
    assert "\n" not in str(exc.value)
    bad = tmp_path / "model.zip"
    bad.write_bytes((out / "model.zip").read_bytes()[:300])
    with pytest.raises(ValueError, match="not a readable MaskablePPO model") as exc:
        load(bad, "maskable:bad", "aens_v1")
    assert "\n" not in str(exc.value)


def test_bad_command_line_exits_2(tmp_path, capsys):
    from train import ppo_maskable

    with pytest.raises(SystemExit) as exc:
        ppo_maskable.main(["--env", "aens_v1", "--failure-shared", "--out", str(tmp_path)])
    assert exc.value.code == 2 and "--failure-shared" in capsys.readouterr().err.strip().splitlines()[-1]


def test_the_adapter_gives_each_slot_its_own_mask():
    from dgenv.envs import make_parallel
    from train.ppo_maskable import make_vec

    envs = [make_parallel("ieee37_3mt_v1", agent_death=False, scenarios="train") for _ in range(2)]
    vec = make_vec(envs, 0)
    obs = vec.reset()
    masks = np.stack(vec.env_method("action_masks"))
    assert obs.shape == (6,) + envs[0].observation_space(envs[0].possible_agents[0]).shape
    assert masks.shape == (6, int(np.sum(envs[0].action_space(envs[0].possible_agents[0]).nvec)))
    infos = envs[1].core.infos(0)
    assert not masks.all()
    assert (masks[3:] == np.stack([np.asarray(d["action_mask_flat"], dtype=bool) for d in infos])).all()
    vec.close()
