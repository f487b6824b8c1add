"""dgenv headroom: the hindsight oracle, its files, and the benchmark's scores against it."""

import json

import numpy as np
import pytest

from dgenv.envs import ENVS, ENVS_V1, make_parallel
from dgenv.headroom import SEGMENTS, Space, decode, encode, run_headroom, seed_schedules
from dgenv.policies.rules import Constant
from dgenv.policy_benchmark import run_benchmark, run_policy_episode
from dgenv.scenarios import get_set

ENV = "ieee37_3mt_v0"
N = 3


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    out = tmp_path_factory.mktemp("headroom")
    return run_headroom(ENV, "test", out, n=N, particles=6, generations=1, seed=0, progress=False), out


@pytest.mark.parametrize("space", [Space(5, 3), Space(4, 2, 5, 4, True)])
def test_encoding_round_trip(space):
    s = seed_schedules(space, 1, 0.1, 0.02)
    back = decode(encode(s, space), space, 0.02)
    for field in ("setting", "fuel", "vref", "iso"):
        assert np.array_equal(getattr(back, field), getattr(s, field)), field
    assert np.array_equal(np.isfinite(back.trip), np.isfinite(s.trip))
    fin = np.isfinite(s.trip)
    assert np.allclose(back.trip[fin], s.trip[fin], atol=0.02 + 1e-9)
    assert s.setting.shape == (len(s), space.A, len(SEGMENTS) - 1)
    # fixed PSS first; every non-empty set of DGs tripped at every grid time
    assert (s.setting[0] == 1).all() and not np.isfinite(s.trip[0]).any()
    tripping = {tuple(np.isfinite(t)) for t in s.trip}
    assert len(tripping) == 2 ** space.A


def test_files_and_fields(head):
    res, out = head
    for name in ("headroom.json", "headroom.md", "headroom.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    data = json.loads((out / "headroom.json").read_text())
    assert data["format"] == "dgenv-headroom" and data["schema_version"] == 1 and data["n"] == N
    for p in ("fixed-pss", "no-pss", "oracle"):
        for key in ("secure_share", "stable_share", "cost_mean"):
            d = data["policies"][p][key]
            assert d["lo"] <= d["value"] <= d["hi"]
    for key in ("headroom_secure_share", "headroom_stable_share", "headroom_cost"):
        assert set(data[key]) == {"value", "lo", "hi"}
    md = (out / "headroom.md").read_text()
    assert "| oracle |" in md and "Headroom" in md


def test_oracle_never_worse_than_fixed_and_matches_the_env(head):
    res, _ = head
    rows = {p: [r for r in res["episodes"] if r["policy"] == p] for p in ("fixed-pss", "no-pss", "oracle")}
    for f, o in zip(rows["fixed-pss"], rows["oracle"]):
        assert o["cost"] <= f["cost"] + 1e-12
    # the search's fixed-PSS episodes are the benchmark's own (same core rules, same cost)
    scns = list(get_set("test", "ieee37_3mt"))[:N]
    env = make_parallel("ieee37_3mt", scenarios=scns, agent_death=False)
    for s, f in zip(scns, rows["fixed-pss"]):
        row = run_policy_episode(env, Constant(0), s)
        assert row["verdict"] == f["verdict"]
        assert row["cost"] == pytest.approx(f["cost"], rel=1e-9, abs=1e-12)
    gain = np.array([f["cost"] - o["cost"] for f, o in zip(rows["fixed-pss"], rows["oracle"])])
    assert res["headroom_cost"]["value"] == pytest.approx(gain.sum() / sum(r["cost"] for r in rows["fixed-pss"]))


@pytest.mark.slow
def test_benchmark_scores_against_the_oracle(head, tmp_path):
    _, out = head
    res = run_benchmark(ENV, "fixed-pss,all-trip,random", "test", tmp_path, n=N, seed=0, progress=False,
                        headroom=out / "headroom.json")
    sc = res["scores"]
    assert set(sc) == {"fixed-pss", "all-trip", "random", "oracle"}
    assert sc["fixed-pss"]["score_mean"]["value"] == 0.0
    assert sc["random"]["score_mean"]["value"] < 0 and sc["all-trip"]["score_mean"]["value"] < 0
    assert sc["oracle"]["score_mean"]["value"] >= 0
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["format"] == "dgenv-benchmark-summary" and data["against"] == "fixed-pss"
    for p in ("fixed-pss", "all-trip", "random", "oracle"):
        for key in ("secure_share", "stable_share", "score_mean", "score_iqm", "prob_improvement"):
            d = data["policies"][p][key]
            assert d["lo"] <= d["value"] + 1e-12 and d["value"] <= d["hi"] + 1e-12
    with pytest.raises(ValueError, match="headroom"):
        run_benchmark(ENV, "fixed-pss", "test", None, n=N + 1, progress=False, headroom=out / "headroom.json")
    with pytest.raises(ValueError, match="against"):
        run_benchmark(ENV, "fixed-pss", "test", None, n=1, progress=False, against="mas")


def test_bad_arguments():
    with pytest.raises(ValueError, match="particles"):
        run_headroom(ENV, "test", None, n=1, particles=-1, progress=False)
    with pytest.raises(ValueError, match="n:"):
        run_headroom(ENV, "test", None, n=0, progress=False)


def test_time_only_policy_replays_the_searched_schedule():
    """The benchmark's time-only policy and the search's evaluator give the same episode for one
    schedule (settings switched by segment, one DG tripped 40 ms after the onset)."""
    from dgenv.headroom import Evaluator, Schedules
    from dgenv.policies.time_only import TimeOnly

    scn = list(get_set("train", "ieee37_3mt"))[0]
    S = len(SEGMENTS) - 1
    setting = np.array([[[1, 4, 4, 2, 2, 0], [1] * S, [3] * S]])
    trip = np.array([[np.inf, 0.04, np.inf]])
    ev = Evaluator("ieee37_3mt_v0", batch=2)
    row = ev.run(scn, Schedules(setting, trip))[0]
    sched = {"agents": ["MT1", "MT2", "MT3"], **Schedules(setting, trip).row(0)}
    assert Schedules.from_row(sched).row(0) == Schedules(setting, trip).row(0)
    env = make_parallel("ieee37_3mt", scenarios=[scn], agent_death=False)
    got = run_policy_episode(env, TimeOnly(sched), scn)
    assert got["trips"] == row["trips"] == 1
    assert got["verdict"] == row["verdict"]
    assert got["cost"] == pytest.approx(row["cost"], rel=1e-9, abs=1e-12)


def test_time_only_schedule_file_checks(tmp_path):
    from dgenv.time_only import load_schedule

    bad = tmp_path / "s.json"
    bad.write_text(json.dumps({"format": "dgenv-time-only", "schema_version": 1, "case": "aens",
                               "agents": ["G_P", "G_S"],
                               "settings": [[1] * 6, [1] * 6], "trip_s": [None, None]}))
    with pytest.raises(ValueError, match="case"):
        load_schedule(bad, "ieee37_3mt")
    with pytest.raises(ValueError, match="time-only: path: .* does not exist"):
        load_schedule(tmp_path / "missing.json", "aens")
    bad.write_text(json.dumps({"format": "dgenv-time-only", "schema_version": 1, "case": "aens",
                               "agents": ["G_P", "G_S"],
                               "settings": [[1] * 6], "trip_s": [None, None]}))
    with pytest.raises(ValueError, match="one entry per agent"):
        load_schedule(bad, "aens")
    with pytest.raises(ValueError, match="task version"):
        load_schedule(bad, "aens", version=1)


@pytest.mark.slow
def test_v1_oracle_and_levers_in_the_benchmark(tmp_path):
    """On a v1 task the search drives the fuel, voltage and breaker levers; the time-only
    policy replays a v1 schedule with a runback and a voltage offset exactly as the search ran it."""
    from dgenv.headroom import Evaluator, Schedules
    from dgenv.policies.time_only import TimeOnly

    res = run_headroom("ieee37_3mt_v1", "test", tmp_path, n=2, particles=4, generations=1, progress=False)
    assert res["policies"]["oracle"]["cost_mean"]["value"] <= res["policies"]["fixed-pss"]["cost_mean"]["value"]
    assert "references_share_of_gain" in res["levers"]
    scn = list(get_set("train", "ieee37_3mt"))[3]
    S = len(SEGMENTS) - 1
    sched = Schedules(np.full((1, 3, S), 1), np.array([[np.inf, np.inf, 0.3]]),
                      np.full((1, 3, S), 4), np.full((1, 3, S), 3))
    ev = Evaluator("ieee37_3mt_v1", batch=1)
    row = ev.run(scn, sched)[0]
    env = make_parallel("ieee37_3mt_v1", scenarios=[scn])
    got = run_policy_episode(env, TimeOnly({"agents": ["MT1", "MT2", "MT3"], **sched.row(0)}), scn)
    assert got["trips"] == row["trips"] == 1
    assert got["cost"] == pytest.approx(row["cost"], rel=1e-9, abs=1e-12)
    fixed = run_policy_episode(env, Constant(0), scn)
    assert fixed["cost"] != pytest.approx(got["cost"])          # the levers changed the episode


TASKS = tuple(info.name for infos in (ENVS, ENVS_V1) for info in infos.values())


@pytest.mark.parametrize("task", TASKS)
def test_shipped_files_fit_their_task(task):
    """Every task ships a time-only schedule for its agents and version; every shipped headroom
    file covers all the scenarios of its set, with the oracle never above fixed PSS."""
    from dgenv.envs import info_for
    from dgenv.headroom import shipped_path as headroom_path
    from dgenv.policy_benchmark import load_headroom
    from dgenv.time_only import load_schedule, shipped_path

    info = info_for(task)
    sched = load_schedule(shipped_path(task), info.case, info.version)
    assert len(sched["settings"]) == len(sched["agents"])
    for set_name in ("test", "test-ood"):
        path = headroom_path(task, set_name)
        if not path.is_file():
            continue
        ids = [s.id for s in get_set(set_name, info.case)]
        rows = load_headroom(path, ids)
        data = json.loads(path.read_text())
        assert data["env"] == task and data["scenarios"] == set_name and data["n"] == len(ids)
        assert data["policies"]["oracle"]["cost_mean"]["value"] <= data["policies"]["fixed-pss"]["cost_mean"]["value"]
        assert all(np.isfinite(r["cost"]) for r in rows.values())
