"""dgenv.policy_benchmark: the policies on the same frozen scenarios, the metrics and the files."""

import csv

import pytest

from dgenv.policies import parse_policies
from dgenv.policy_benchmark import run_benchmark, wilson_ci

ENV = "ieee37_3mt_v0"
N = 4                       # test/0000-0003: three faults that pull terminals below 0.5 pu, one that does not
POLICIES = "no-pss,fixed-pss,ieee1547-trip,random,mas"


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    return run_benchmark(ENV, POLICIES, "test", out, n=N, seed=3, progress=False, headroom=None), out


def _by(res, policy):
    return [e for e in res["episodes"] if e["policy"] == policy]


def test_files_and_rows(bench):
    res, out = bench
    for name in ("benchmark.csv", "per_episode.csv", "report.md", "benchmark.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    with open(out / "benchmark.csv") as fh:
        summary = list(csv.DictReader(fh))
    with open(out / "per_episode.csv") as fh:
        episodes = list(csv.DictReader(fh))
    assert [r["policy"] for r in summary] == POLICIES.split(",")
    assert len(episodes) == 5 * N
    report = (out / "report.md").read_text()
    assert "| policy |" in report and all(f"| {p} |" in report for p in POLICIES.split(","))


def test_same_scenarios_for_every_policy(bench):
    res, _ = bench
    assert len(res["scenarios"]) == N
    for p in POLICIES.split(","):
        assert [e["scenario"] for e in _by(res, p)] == res["scenarios"]


def test_summary_consistent_with_episodes(bench):
    res, _ = bench
    for s in res["summary"]:
        eps = _by(res, s["policy"])
        assert s["episodes"] == N
        assert s["stable_share"] == pytest.approx(sum(e["stable"] for e in eps) / N)
        assert s["j_lca_mean"] == pytest.approx(sum(e["j_lca"] for e in eps) / N)
        assert s["j_lca_lo"] <= s["j_lca_mean"] <= s["j_lca_hi"]
        assert s["stable_lo"] <= s["stable_share"] <= s["stable_hi"]
        assert s["les_total"] == sum(e["les"] for e in eps)
        assert s["online_share"] == pytest.approx(sum(e["online"] for e in eps) / (3 * N))
        assert s["decision_ms_mean"] >= 0 and all(e["ens_kwh"] >= 0 for e in eps)
        for e in eps:
            assert e["stable"] == (e["verdict"] == "stable")
            assert e["online"] + e["les"] == e["n_dgs"]      # without reconnection, every trip sends its LES


def test_fixed_pss_keeps_every_dg_and_trip_rule_opens_them_below_half_a_pu(bench):
    res, _ = bench
    fixed, trip = _by(res, "fixed-pss"), _by(res, "ieee1547-trip")
    assert all(e["online"] == 3 and e["les"] == 0 and e["ens_kwh"] == 0 for e in fixed if e["stable"])
    dipped = [i for i, e in enumerate(fixed) if e["v_min_pu"] < 0.5]
    assert dipped and len(dipped) < N
    for i in dipped:
        assert trip[i]["online"] < 3 and trip[i]["les"] >= 1 and trip[i]["ens_kwh"] > 0
    for i in set(range(N)) - set(dipped):             # no dip below 0.5 pu: the same episode as fixed-pss
        assert trip[i]["online"] == 3 and trip[i]["j_lca"] == fixed[i]["j_lca"]
    summary = {s["policy"]: s for s in res["summary"]}
    assert summary["ieee1547-trip"]["online_share"] < summary["fixed-pss"]["online_share"]
    assert summary["random"]["les_total"] > 0


def test_rerun_with_the_same_seed_is_identical(bench):
    res, _ = bench
    again = run_benchmark(ENV, "fixed-pss,random", "test", None, n=N, seed=3, progress=False)
    keys = ("scenario", "verdict", "j_lca", "online", "les", "ens_kwh", "steps", "v_min_pu", "reward")
    for p in ("fixed-pss", "random"):
        assert [[e[k] for k in keys] for e in _by(again, p)] == [[e[k] for k in keys] for e in _by(res, p)]
    assert again["files"] == {}


def test_bad_policy_names():
    with pytest.raises(ValueError, match="'bogus'"):
        parse_policies("fixed-pss,bogus")
    with pytest.raises(ValueError, match="needs a model path"):
        parse_policies("ppo:")
    with pytest.raises(ValueError, match="twice"):
        parse_policies("random,random")
    with pytest.raises(ValueError, match="'nope'"):
        run_benchmark(ENV, "nope", "test", None, n=1, progress=False)
    with pytest.raises(ValueError, match="no model file"):
        run_benchmark(ENV, "ppo:/nonexistent/model.zip", "test", None, n=1, progress=False)
    with pytest.raises(ValueError, match="n: "):
        run_benchmark(ENV, "random", "test", None, n=0, progress=False)


def test_wilson_interval():
    lo, hi = wilson_ci(5, 10)
    assert lo < 0.5 < hi and lo == pytest.approx(1 - hi)
    assert wilson_ci(0, 4)[0] == 0.0


def test_failure_shared_changes_only_the_reward():
    """``failure_shared``: the same episodes and metrics; a failure also charges the DGs that
    tripped before it, so the reward only falls, by at most ``w_instability`` per DG."""
    pols = "fixed-pss,random"
    base = run_benchmark("aens_v0", pols, "test", None, n=4, seed=3, progress=False)
    shared = run_benchmark("aens_v0", pols, "test", None, n=4, seed=3, progress=False, failure_shared=True)
    lower = 0
    for x, y in zip(base["episodes"], shared["episodes"]):
        assert {k: v for k, v in x.items() if k not in ("reward", "decision_ms")} == \
               {k: v for k, v in y.items() if k not in ("reward", "decision_ms")}
        if x["les"] == 0:
            assert y["reward"] == x["reward"]
        assert x["reward"] - 10.0 * x["n_dgs"] - 1e-9 <= y["reward"] <= x["reward"]
        lower += y["reward"] < x["reward"] - 1.0
    assert lower >= 1                  # the random policy trips one generator, then the other (a blackout)
    with pytest.raises(ValueError, match="failure_shared"):
        run_benchmark("aens_v0", "fixed-pss", "test", None, n=1, progress=False, failure_shared="yes")


def test_known_anchor_rows_give_the_same_scores():
    from dgenv.policy_benchmark import run_benchmark

    first = run_benchmark("ieee37_3mt_v1", "all-trip", scenarios="test", n=3, progress=False)
    anchor = [r for r in first["episodes"] if r["policy"] == "fixed-pss"]
    assert anchor == [] or len(anchor) == 3
    ref = run_benchmark("ieee37_3mt_v1", "fixed-pss", scenarios="test", n=3, progress=False)
    rows = [r for r in ref["episodes"] if r["policy"] == "fixed-pss"]
    again = run_benchmark("ieee37_3mt_v1", "all-trip", scenarios="test", n=3, progress=False,
                          known={"fixed-pss": rows})
    assert again["scores"]["all-trip"] == first["scores"]["all-trip"]
    def rows_of(res):          # the decision time is wall-clock
        return [{k: v for k, v in r.items() if k != "decision_ms"}
                for r in res["episodes"] if r["policy"] == "all-trip"]

    assert rows_of(again) == rows_of(first)
    with pytest.raises(ValueError, match="known: the rows of 'fixed-pss' are for other scenarios"):
        run_benchmark("ieee37_3mt_v1", "all-trip", scenarios="test", n=2, progress=False, known={"fixed-pss": rows})
    with pytest.raises(ValueError, match="known: 'mas' is not one of the policies run"):
        run_benchmark("ieee37_3mt_v1", "all-trip", scenarios="test", n=3, progress=False, known={"mas": rows})


def test_summary_names_the_shipped_headroom_file_relative_to_the_package(tmp_path):
    import json

    from dgenv.policy_benchmark import run_benchmark

    run_benchmark("ieee37_3mt_v1", "fixed-pss", scenarios="test", out_dir=tmp_path / "b", n=2, progress=False)
    shown = json.loads((tmp_path / "b" / "summary.json").read_text())["headroom"]
    assert shown == "dgenv/data/headroom/ieee37_3mt_v1__test.json"
