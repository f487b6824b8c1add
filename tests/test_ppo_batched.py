"""train/ppo_batched.py and dgenv.policies.learned.native: the batched native PPO, its outputs, masks,
seeding, checkpoints, the benchmark loader and the command line (tiny budgets)."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from dgenv.envs import make_parallel
from dgenv.policies.learned.evaluation import EVAL_FIELDS
from dgenv.policies.learned.native import Heads, NativePolicy, load
from train import ppo_batched
from train.ppo_batched import CLOCK_FIELDS, PROGRESS_FIELDS, Trainer

ROOT = Path(__file__).resolve().parents[1]
V0, V1 = "ieee37_2mt_v0", "aens_v1"
TINY = ["--num-envs", "8", "--num-steps", "32", "--eval-n", "2", "--quiet"]     # 512 agent-steps per rollout


def _recording(monkeypatch):
    """Patch the trainer's vector env so that every step's action is checked against the mask in
    force (the previous reset/step's ``action_mask``) and recorded; returns the records."""
    records = {"actions": [], "illegal": 0, "vec": None}
    make = ppo_batched.make_vec

    def make_vec(gym_id, num_envs, env_options):
        vec = make(gym_id, num_envs, env_options)
        records["vec"] = vec
        reset, step = vec.reset, vec.step
        core = vec.core
        nvec = list(core.nvec) if getattr(core, "version", 0) == 1 else [core.n_actions]
        offs = np.r_[0, np.cumsum(nvec)[:-1]]
        last = {}

        def rec_reset(**kw):
            s, info = reset(**kw)
            last["mask"] = info["action_mask"].reshape(num_envs, core.A, -1)
            return s, info

        def rec_step(act):
            a = np.asarray(act).reshape(num_envs, core.A, len(nvec))
            chosen = np.take_along_axis(last["mask"], a + offs, axis=2)
            records["illegal"] += int((chosen == 0).sum())
            records["actions"].append(a.copy())
            s, r, te, tr, info = step(act)
            last["mask"] = info["action_mask"].reshape(num_envs, core.A, -1)
            return s, r, te, tr, info

        vec.reset, vec.step = rec_reset, rec_step
        return vec

    monkeypatch.setattr(ppo_batched, "make_vec", make_vec)
    return records


@pytest.fixture(scope="module")
def v0_mappo(tmp_path_factory):
    """ieee37_2mt_v0, mappo, settings only (allow_disconnect=False), through main()."""
    mp = pytest.MonkeyPatch()
    records = _recording(mp)
    out = tmp_path_factory.mktemp("v0_mappo")
    meta = ppo_batched.main(["--env", V0, "--algo", "mappo", "--steps", "2048", "--seed", "1", "--eval-every", "1024",
                             "--no-disconnect", "--out", str(out), *TINY])
    mp.undo()
    return meta, out, records


@pytest.fixture(scope="module")
def v1_ippo(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    records = _recording(mp)
    out = tmp_path_factory.mktemp("v1_ippo")
    meta = ppo_batched.main(["--env", V1, "--algo", "ippo", "--steps", "1024", "--seed", "2", "--eval-every", "1024",
                             "--out", str(out), *TINY])
    mp.undo()
    return meta, out, records


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_outputs_and_columns(v0_mappo):
    meta, out, _ = v0_mappo
    for name in ("progress.csv", "eval.csv", "model.pt", "best_model.pt", "policy.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    prog = _rows(out / "progress.csv")
    assert tuple(prog[0]) == PROGRESS_FIELDS
    assert [int(r["agent_steps"]) for r in prog] == [512, 1024, 1536, 2048]
    assert all(float(r["agent_steps_per_s"]) > 0 for r in prog)
    ev = _rows(out / "eval.csv")
    assert tuple(ev[0]) == EVAL_FIELDS
    assert [int(r["agent_steps"]) for r in ev] == [1024, 2048]
    assert all(int(r["episodes"]) == 2 for r in ev)
    side = json.loads((out / "policy.json").read_text())
    assert side["env"] == V0 and side["case"] == "ieee37_2mt" and side["version"] == 0 and side["algo"] == "mappo"
    assert side["env_options"] == {"num_threads": 1, "scenarios": "train", "agent_death": False,
                                   "action_mode": "discrete", "allow_disconnect": False}
    assert side["command"].startswith("python -m train.ppo_batched --env ieee37_2mt_v0")
    assert side["options"]["num_envs"] == 8 and side["hyperparameters"]["lr"] == 2.5e-4
    assert side["eval"]["final"]["agent_steps"] == 2048
    best = min(ev, key=lambda r: (float(r["cost_mean"]), -float(r["secure_share"])))
    assert side["eval"]["best"]["agent_steps"] == int(best["agent_steps"])
    ck = torch.load(out / "best_model.pt", weights_only=True)
    assert ck["meta"]["eval"]["agent_steps"] == int(best["agent_steps"])
    assert side["agent_steps_per_s"] > 0 and "torch" in side["versions"]


def test_mappo_critic_sees_the_state(v0_mappo):
    meta, out, _ = v0_mappo
    env = make_parallel(V0)
    ck = torch.load(out / "model.pt", weights_only=True)
    assert ck["meta"]["critic_dim"] == env.state_space.shape[0] == meta["network"]["critic_input"]
    assert ck["critic"]["0.weight"].shape[1] == env.state_space.shape[0]
    a0 = env.possible_agents[0]
    assert ck["actor"]["0.weight"].shape[1] == env.observation_space(a0).shape[0] + len(env.possible_agents)


def test_masked_actions_never_sampled(v0_mappo, v1_ippo):
    for _, _, rec in (v0_mappo, v1_ippo):
        acts = np.concatenate(rec["actions"])
        assert acts.shape[0] >= 32 and rec["illegal"] == 0
    acts = np.concatenate(v0_mappo[2]["actions"])[..., 0]
    K = v0_mappo[2]["vec"].core.K
    assert (acts > 0).any()                                      # settings are chosen...
    assert not (acts == K + 1).any()                             # ...but never the masked disconnect
    v1 = np.concatenate(v1_ippo[2]["actions"])
    assert v1.shape[-1] == 4 and (v1[..., 3] == 1).any()        # v1: the breaker is opened sometimes


def test_heads_never_sample_a_masked_choice():
    g = torch.Generator().manual_seed(0)
    heads = Heads([9, 6, 5, 4])
    logits = torch.randn(4000, 24, generator=g) * 5
    mask = torch.rand(4000, 24, generator=g) < 0.4
    for s in heads.slices:
        mask[:, s.start] = True                                  # keep/hold stays legal
    logits[~mask] += 50.0                                        # the masked choices look best
    act, logp = heads.sample(logits, mask, g)
    offs = torch.tensor([s.start for s in heads.slices])
    assert mask.gather(1, act + offs).all()
    lp, ent = heads.evaluate(logits, mask, act)
    assert torch.allclose(lp, logp) and torch.isfinite(ent).all()
    assert mask.gather(1, heads.greedy(logits, mask) + offs).all()


def test_same_seed_same_progress(tmp_path):
    runs = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        ppo_batched.main(["--env", V0, "--algo", "ippo", "--steps", "1024", "--seed", "5", "--eval-every", "100000",
                          "--out", str(out), *TINY])
        runs.append([{f: r[f] for f in PROGRESS_FIELDS if f not in CLOCK_FIELDS} for r in _rows(out / "progress.csv")])
    assert len(runs[0]) == 2 and runs[0] == runs[1]
    assert runs[0][0]["policy_loss"] != runs[0][1]["policy_loss"]


def test_reload_gives_the_same_actions(tmp_path):
    opts = {**ppo_batched.DEFAULTS, "algo": "mappo", "steps": 512, "num_envs": 8, "num_steps": 32, "eval_n": 1,
            "eval_every": 10_000, "seed": 3}
    tr = Trainer(V1, opts, dict(ppo_batched.FIXED_ENV_OPTIONS))
    tr.run(tmp_path, quiet=True)
    before = NativePolicy(tr.agent, tr.obs_norm, tr.meta())
    after = load(tmp_path / "model.pt", env_name=V1)
    assert after.agent.critic_dim == make_parallel(V1).state_space.shape[0]
    env = make_parallel(V1, agent_death=False)
    obs, infos = env.reset(seed=0)
    before.start(env, infos, 0)
    after.start(env, infos, 0)
    seen = set()
    for _ in range(30):
        a, b = before(obs, infos), after(obs, infos)
        assert {k: v.tolist() for k, v in a.items()} == {k: v.tolist() for k, v in b.items()}
        seen.update(tuple(v.tolist()) for v in a.values())
        obs, _, _, _, infos = env.step(a)
        if not env.agents:
            break
    assert len(seen) >= 1


def test_benchmark_runs_and_refuses_another_task(v0_mappo, tmp_path):
    from dgenv.policy_benchmark import run_benchmark

    _, out, _ = v0_mappo
    model = out / "model.pt"
    res = run_benchmark(V0, f"fixed-pss,native:{model}", "test", tmp_path / "b", n=3, progress=False, headroom=None)
    rows = [s for s in res["summary"] if s["policy"] == f"native:{model}"]
    assert len(rows) == 1 and rows[0]["episodes"] == 3
    assert (tmp_path / "b" / "benchmark.csv").is_file()
    with pytest.raises(ValueError, match="field 'env' is 'ieee37_2mt_v0'"):
        run_benchmark("ieee37_2mt_v1", f"native:{model}", "test", None, n=1, progress=False, headroom=None)
    with pytest.raises(ValueError, match="allow_disconnect"):   # the benchmark env must have the recorded options
        from dgenv.policies.learned import check_task

        pol = load(model, env_name=V0)
        check_task(pol, make_parallel(V0, agent_death=False), V0)
    assert load(model, env_name=V0).env_options == {"allow_disconnect": False}


def test_bad_checkpoint_files(tmp_path):
    with pytest.raises(ValueError, match="no model file"):
        load(tmp_path / "missing.pt")
    good = Path(tmp_path / "trunc.pt")
    good.write_bytes(b"PK\x03\x04 not a whole file")
    with pytest.raises(ValueError, match="not a readable native PPO checkpoint") as exc:
        load(good)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("args, word", [(["--algo", "foo"], "--algo"), (["--steps", "0"], "--steps"),
                                        (["--lr", "-1"], "--lr")])
def test_bad_cli_input_exits_2_with_one_line(tmp_path, args, word):
    p = subprocess.run([sys.executable, "-m", "train.ppo_batched", "--env", V0, "--out", str(tmp_path / "o"), *args],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("env_name", [V0, V1])
def test_vector_agent_observations_match_the_parallel_env(env_name):
    from dgenv.envs import info_for
    from dgenv.scenarios import get_set

    scn = get_set("train", info_for(env_name).case)[0]
    vec = ppo_batched.make_vec(info_for(env_name).gym_id, 2, {"scenarios": [scn], "agent_death": False})
    with pytest.raises(RuntimeError, match="reset"):
        vec.agent_observations()
    par = make_parallel(env_name, scenarios=[scn], agent_death=False)
    state, info = vec.reset(seed=0)
    obs, _ = par.reset(seed=0)
    for step in range(3):
        local = vec.agent_observations()
        assert local.dtype == np.float32 and local.shape[:2] == (2, len(par.possible_agents))
        for i, a in enumerate(par.possible_agents):
            n = obs[a].shape[0]
            np.testing.assert_array_equal(local[1, i, :n], obs[a])
            assert not local[1, i, n:].any()
        np.testing.assert_array_equal(state[1], par.state())
        keep = np.zeros(vec.action_space.shape, dtype=np.int64)
        state, *_ = vec.step(keep)
        obs, *_ = par.step({a: (np.zeros(4, dtype=np.int64) if env_name == V1 else 0) for a in par.agents})


def test_budget_below_one_rollout_shortens_it():
    opts = {**ppo_batched.DEFAULTS, "steps": 100, "num_envs": 8, "num_steps": 128}
    tr = Trainer(V0, opts, dict(ppo_batched.FIXED_ENV_OPTIONS))
    assert tr.opts["num_steps"] == 7 and tr.batch == 112 and tr.iterations == 1
    tr.vec.close()
