"""The trainers' validation evaluation measures what ``dgenv benchmark`` measures."""

import pytest

from dgenv.policies import make_policy
from dgenv.policies.learned.evaluation import EVAL_FIELDS, evaluate_policy
from dgenv.policy_benchmark import run_benchmark


@pytest.mark.parametrize("env_name", ["ieee37_3mt_v1", "aens_v0"])
def test_val_evaluation_equals_the_benchmark_row(env_name):
    got = evaluate_policy(make_policy("all-trip", env_name), env_name, "val", n=4)
    res = run_benchmark(env_name, "all-trip", scenarios="val", n=4, headroom=None, progress=False)
    row = next(r for r in res["summary"] if r["policy"] == "all-trip")
    for key in ("cost_mean", "secure_share", "stable_share", "j_lca_mean", "return_mean"):
        assert got[key] == pytest.approx(row[key], rel=1e-12, abs=1e-12), key
    assert set(EVAL_FIELDS) - {"agent_steps", "wall_s"} <= set(got)


def test_a_bad_count_is_refused():
    with pytest.raises(ValueError, match="n: must be a positive integer"):
        evaluate_policy(make_policy("fixed-pss", "ieee37_3mt_v1"), "ieee37_3mt_v1", "val", n=0)
