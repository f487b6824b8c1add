"""dgenv.policies: one Policy protocol for every policy, one registry, used by the benchmark and play."""
from __future__ import annotations

import numpy as np
import pytest

from dgenv import policy_benchmark
from dgenv.policies import BUILTIN_POLICIES, Policy, make_play_policy, make_policy, parse_policies, registry

UNKNOWN = ("policies: unknown policy 'nope'; known: no-pss, fixed-pss, ieee1547-trip, all-trip, time-only, mas, "
           "random, ppo:PATH, native:PATH, maskable:PATH, rllib:CHECKPOINT")


@pytest.mark.parametrize("env_name", ["ieee37_3mt_v0", "ieee37_3mt_v1"])
@pytest.mark.parametrize("name", BUILTIN_POLICIES)
def test_every_builtin_policy_satisfies_the_protocol(name, env_name):
    pol = make_policy(name, env_name, 0)
    assert isinstance(pol, Policy)
    assert pol.mode in ("discrete", "continuous", "mas")
    assert isinstance(pol.env_options, dict)


@pytest.mark.parametrize("name", ["keep", "random", "setting:1", "tests.test_policies:_keep_all"])
def test_every_play_policy_satisfies_the_protocol(name):
    pol = make_play_policy(name, 0)
    assert isinstance(pol, Policy)
    assert pol.mode in (None, "discrete")


def test_learned_policy_classes_satisfy_the_protocol():
    from dgenv.policies.learned.maskable import MaskableShared
    from dgenv.policies.learned.native import NativePolicy
    from dgenv.policies.learned.rllib import RLlibShared
    from dgenv.policies.learned.sb3 import CentralLearned, SharedLearned

    made = [SharedLearned(object()), CentralLearned(object(), "ppo:x", "continuous"), MaskableShared(object()),
            RLlibShared(None, 3, [2]), NativePolicy(None, None, {"env_options": {"allow_disconnect": False}})]
    for pol in made:
        assert isinstance(pol, Policy), type(pol).__name__
    assert made[1].mode == "continuous"
    assert made[4].env_options == {"allow_disconnect": False}


def test_an_object_without_start_is_not_a_policy():
    class Half:
        mode, env_options = "discrete", {}

        def __call__(self, obs, infos):
            return {}

    assert not isinstance(Half(), Policy)


def test_the_registry_refuses_an_unknown_name():
    with pytest.raises(ValueError) as exc:
        make_policy("nope", "ieee37_3mt_v0")
    assert str(exc.value) == UNKNOWN
    with pytest.raises(ValueError) as exc:
        parse_policies("fixed-pss,nope")
    assert str(exc.value) == UNKNOWN
    with pytest.raises(ValueError) as exc:
        make_play_policy("nope")
    assert str(exc.value) == "--policy 'nope': expected keep, random, setting:K or MODULE:CALLABLE"


def test_the_benchmark_keeps_no_policy_code():
    own = {n for n, o in vars(policy_benchmark).items() if getattr(o, "__module__", None) == "dgenv.policy_benchmark"}
    assert not [n for n in own if isinstance(getattr(policy_benchmark, n), type)]
    assert not own & {"make_policy", "parse_policies", "check_task", "load_learned", "learned_prefix",
                      "load_learned_any"}
    assert not hasattr(policy_benchmark, "LEARNED_LOADERS")


def test_learned_loaders_point_into_the_package():
    import importlib

    for prefix, target in registry.LEARNED_LOADERS.items():
        module, func = target.split(":")
        assert module.startswith("dgenv.policies.learned."), prefix
        if prefix in ("ppo:", "maskable:"):
            assert callable(getattr(importlib.import_module(module), func))


def test_the_benchmark_gets_its_policies_from_the_registry(monkeypatch):
    calls = []
    make = registry.make_policy

    def spy(name, env_name, seed=0):
        calls.append((name, env_name, seed))
        return make(name, env_name, seed)

    monkeypatch.setattr(registry, "make_policy", spy)
    res = policy_benchmark.run_benchmark("ieee37_3mt_v0", "all-trip", n=1, seed=4, progress=False, headroom=None)
    assert calls == [("all-trip", "ieee37_3mt_v0", 4), ("fixed-pss", "ieee37_3mt_v0", 4)]
    assert [r["policy"] for r in res["summary"]] == ["all-trip"]


def _keep_all(env, obs, infos):
    return {a: 0 for a in env.agents}


def test_play_gets_its_policy_from_the_registry(monkeypatch, tmp_path):
    from dgenv.envs.play import play

    calls, started = [], []
    make = registry.make_play_policy

    def spy(name, seed=0):
        calls.append((name, seed))
        pol = make(name, seed)
        start = pol.start

        def start_and_note(env, infos, index):
            started.append(index)
            start(env, infos, index)

        pol.start = start_and_note
        return pol

    monkeypatch.setattr(registry, "make_play_policy", spy)
    out = play("ieee37_3mt_v0", "setting:1", scenario="0", out=str(tmp_path / "e.gif"), seed=2, every=50,
               horizon=0.1)
    assert calls == [("setting:1", 2)] and started == [0]
    assert out["steps"] == 5


def test_setting_once_applies_its_setting_at_the_first_interval_only():
    from dgenv.envs import make_parallel

    env = make_parallel("ieee37_3mt_v1")
    try:
        obs, infos = env.reset(seed=0, options={"scenario": 0})
        pol = make_play_policy("setting:2")
        pol.start(env, infos, 0)
        first, second = pol(obs, infos), pol(obs, infos)
        assert all(np.array_equal(a, [3, 0, 0, 0]) for a in first.values())
        assert all(np.array_equal(a, [0, 0, 0, 0]) for a in second.values())
        with pytest.raises(ValueError, match=r"--policy setting:9: K must be in 0\.\."):
            make_play_policy("setting:9").start(env, infos, 0)
    finally:
        env.close()
