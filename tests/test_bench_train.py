"""dgenv.speed.training.train_bench: the native batched PPO and the SB3 shared PPO timed on one task."""

import subprocess
import sys
from pathlib import Path

import pytest

from dgenv.speed.training import train_bench

ROOT = Path(__file__).resolve().parents[1]


def test_train_bench_record():
    res = train_bench("ieee37_2mt_v0", steps=512)
    assert res["task"] == "ieee37_2mt_v0" and res["budget_agent_steps"] == 512 and res["hidden"] == [64, 64]
    assert res["native"]["agent_steps"] >= 512 and res["sb3"]["agent_steps"] >= 512
    assert res["native_agent_steps_per_s"] > 0 and res["sb3_agent_steps_per_s"] > 0
    # the record rounds the ratio to two decimals (and the rates themselves)
    ratio = res["native_agent_steps_per_s"] / res["sb3_agent_steps_per_s"]
    assert res["ratio_native_vs_sb3"] == pytest.approx(ratio, rel=0.01, abs=0.006)
    assert res["sb3"]["ppo"]["policy_kwargs"] == {"net_arch": [64, 64]}
    assert res["machine"]["cores"] >= 1 and len(res["load_avg"]) == 2


def test_train_bench_bad_input():
    with pytest.raises(ValueError, match="steps"):
        train_bench("ieee37_2mt_v0", steps=0)
    p = subprocess.run([sys.executable, "-m", "dgenv.speed", "--train", "--task", "nope"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_cli_bench_train_is_wired():
    p = subprocess.run([sys.executable, "-m", "dgenv", "bench", "--train", "--task", "nope", "--json"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "nope" in p.stderr


def test_bench_shows_its_stages(capfd):
    from dgenv.speed.common import Stages
    from dgenv.speed.environments import env_bench

    stages = Stages(["a", "b"], "stages of a bench")
    stages.next("a")
    stages.next("b")
    stages.close()
    assert "2/2" in capfd.readouterr().err
    res = env_bench(quick=True, cases=("ieee37_2mt",), v1=False)
    err = capfd.readouterr().err
    assert "dgenv bench --env" in err and "1/1" in err
    assert res["single"]["ieee37_2mt"]["steps_per_s"] > 0
