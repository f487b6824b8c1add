"""train/rllib.py on a Ray cluster started inside the test: a tiny MAPPO run on a v1 task with one
remote env runner writes its files, and its checkpoints run in the benchmark (masked, deterministic).

RLlib runs in its own environment (``.venv-rllib``: RLlib 2.60 pins gymnasium 1.2.2): the head and
the trainer are that environment's ``ray`` and Python, the checks and the benchmark run here, on
the suite's own gymnasium, through the Ray-free ``rllib:`` loader.

The head runs as ``ray start --head --block`` in a subprocess with its own temporary folder; the
test ends it by its process id (SIGTERM: the blocking ``ray start`` stops the processes it
started), so no other Ray instance on the machine is touched."""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
ENV = "ieee37_2mt_v1"


def _rllib_python():
    """The Python that runs RLlib: ``DGENV_RLLIB_PYTHON``, else ``.venv-rllib`` (``scripts/setup.sh
    rllib``), else this one; None when none of them imports ``ray.rllib``."""
    for cand in (os.environ.get("DGENV_RLLIB_PYTHON"), str(ROOT / ".venv-rllib" / "bin" / "python"), sys.executable):
        if cand and Path(cand).is_file() and subprocess.run([cand, "-c", "import ray.rllib"], capture_output=True,
                                                            timeout=300).returncode == 0:
            return cand
    return None


RLLIB_PYTHON = _rllib_python()
if RLLIB_PYTHON is None:
    if os.environ.get("DGENV_REQUIRE_RLLIB") == "1":
        raise RuntimeError("DGENV_REQUIRE_RLLIB=1 but no Python with ray[rllib] was found (scripts/setup.sh rllib)")
    pytest.skip("no Python with ray[rllib] (scripts/setup.sh rllib makes .venv-rllib)", allow_module_level=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    ray_bin = Path(RLLIB_PYTHON).with_name("ray")
    port = _free_port()
    tmp = tempfile.mkdtemp(prefix="ray_", dir="/tmp")
    head = subprocess.Popen([str(ray_bin), "start", "--head", "--block", "--node-ip-address", "127.0.0.1",
                             "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
                             "--temp-dir", tmp, "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    address = f"127.0.0.1:{port}"
    deadline = time.time() + 60
    while time.time() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        assert head.poll() is None, "ray start --head exited"
        time.sleep(0.5)
    else:
        head.terminate()
        pytest.fail(f"the Ray head did not listen on {address} within 60 s")
    try:
        yield address
    finally:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait(timeout=30)


@pytest.fixture(scope="module")
def trained(cluster, tmp_path_factory):
    out = tmp_path_factory.mktemp("rllib")
    cfg = out / "cfg.json"
    cfg.write_text(json.dumps({"ppo": {"train_batch_size_per_learner": 128, "minibatch_size": 64, "num_epochs": 1,
                                       "hiddens": [32, 32]}}))
    argv = ["--env", ENV, "--algo", "mappo", "--steps", "500", "--seed", "3", "--n-envs", "2", "--eval-every", "250",
            "--eval-n", "1", "--checkpoint-every", "10000", "--num-env-runners", "1", "--address", cluster,
            "--config", str(cfg), "--no-disconnect", "--out", str(out / "run"), "--quiet"]
    proc = subprocess.run([RLLIB_PYTHON, "-m", "train.rllib", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=400, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / "run", argv


def test_outputs(trained):
    from dgenv.policies.learned.evaluation import EVAL_FIELDS

    out, argv = trained
    side = json.loads((out / "policy.json").read_text())
    assert side["command"] == "python -m train.rllib " + " ".join(argv)
    assert side["env"] == ENV and side["version"] == 1 and side["variant"] == "mappo" and side["central_critic"]
    assert side["agent_steps"] >= 500 and side["num_env_runners"] == 1 and side["cluster_cpus"] == 2
    assert side["env_options"]["allow_disconnect"] is False and side["hiddens"] == [32, 32]
    assert side["agent_steps_per_s"] > 0
    with open(out / "eval.csv") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert tuple(reader.fieldnames) == EVAL_FIELDS
    assert len(rows) >= 2 and int(rows[-1]["agent_steps"]) == side["agent_steps"]
    assert all(int(r["episodes"]) == 1 for r in rows)
    best = min(rows, key=lambda r: (float(r["cost_mean"]), -float(r["secure_share"])))
    assert side["eval"]["best"]["agent_steps"] == int(best["agent_steps"])
    for ck in ("final", "best"):
        assert (out / ck / "dgenv_policy.pt").is_file() and (out / ck / "rllib_checkpoint.json").is_file()


def test_the_policy_is_masked_and_deterministic(trained):
    from dgenv.envs import make_parallel
    from dgenv.policies.learned.rllib import load

    out, _ = trained
    pol, again = load(out / "final", "rllib:x", ENV), load(out / "final", "rllib:y", ENV)
    assert pol.env_options == {"allow_disconnect": False}
    env = make_parallel(ENV, allow_disconnect=False, agent_death=False, scenarios="val")
    obs, infos = env.reset(seed=0)
    pol.start(env, infos, 0)
    again.start(env, infos, 0)
    for _ in range(15):
        act = pol(obs, infos)
        assert {a: x.tolist() for a, x in act.items()} == {a: x.tolist() for a, x in again(obs, infos).items()}
        for a, x in act.items():
            assert all(m[int(c)] for m, c in zip(infos[a]["action_mask"], x)), (a, x)
            assert x[3] != 1            # the disconnect choice is masked
        obs, _, _, _, infos = env.step(act)
        if not env.agents:
            break


def test_the_benchmark_runs_it_and_refuses_another_task(trained):
    from dgenv.policy_benchmark import run_benchmark

    out, _ = trained
    name = f"rllib:{out / 'best'}"
    res = run_benchmark(ENV, f"fixed-pss,{name}", "test", out / "bench", n=2, seed=0, progress=False)
    eps = [e for e in res["episodes"] if e["policy"] == name]
    assert len(eps) == 2 and all(e["trips"] == 0 for e in eps)
    with pytest.raises(ValueError, match="policy.json field 'env'"):
        run_benchmark("ieee37_2mt_v0", name, "test", None, n=1, seed=0, progress=False)


def test_bad_algo_exits_2(tmp_path):
    proc = subprocess.run([RLLIB_PYTHON, "-m", "train.rllib", "--env", ENV, "--algo", "qmix", "--out",
                           str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--algo" in proc.stderr.strip().splitlines()[-1]


def test_the_study_runs_rllib_in_its_own_environment(monkeypatch):
    from dgenv import study

    monkeypatch.setenv("DGENV_RLLIB_PYTHON", RLLIB_PYTHON)
    algo = study.ALGOS["rllib-mappo"]
    assert study.trainer_python(algo) == RLLIB_PYTHON and study.trainer_problem(algo) is None
    cmd = study.trainer_command("rllib-mappo", ENV, 0, 100, Path("x"), 1, 50)
    assert cmd[:3] == [RLLIB_PYTHON, "-m", "train.rllib"] and cmd[-2:] == ["--algo", "mappo"]
    assert study.trainer_python(study.ALGOS["ippo"]) == sys.executable
    monkeypatch.setenv("DGENV_RLLIB_PYTHON", str(ROOT / "no-such-python"))
    if not (ROOT / ".venv-rllib" / "bin" / "python").is_file():
        assert study.trainer_python(algo) == sys.executable
