"""The command line explains itself: refused inputs exit 2 with one line naming the problem, no
traceback and no file left behind; a run's verdict sets the exit code (0 stable, 3 not)."""

import subprocess
import sys

import pytest

from dgenv.cases import load_case
from dgenv.sim.engine import Simulator, step_limit
from dgenv.sim.system import DynamicSystem

WSCC = ["simulate", "wscc9", "--fault", "line=7-5", "--t-fault", "0.1", "--t-clear", "0.15",
        "--clear-mode", "keep", "--t-end", "0.3"]


def dgenv(*args, cwd=None, timeout=120):
    """Run ``python -m dgenv args``; return (exit code, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "dgenv", *map(str, args)], capture_output=True, text=True,
                       cwd=cwd, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def refused(args, tmp_path, *needles):
    """Assert ``dgenv args`` exits 2 with one stderr line holding every needle, and writes nothing."""
    before = set(tmp_path.rglob("*"))
    rc, out, err = dgenv(*args, cwd=tmp_path)
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in out + err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("dgenv: error:"), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert set(tmp_path.rglob("*")) == before
    return lines[0]


def test_step_above_stability_limit_is_refused_by_the_simulator():
    system = DynamicSystem(load_case("wscc9"))
    h_max, mode = step_limit(system)
    assert 0.02 < h_max < 0.03                     # the EXST1 TR = 10 ms lag: 2.785 x 0.01 s
    assert "G" in mode
    Simulator(system, dt=0.005, record="none")     # the default step stays accepted
    with pytest.raises(ValueError, match=r"dt: 0\.03 s is above .*stability limit 0\.02\d+ s") as e:
        Simulator(system, dt=0.03)
    assert mode in str(e.value)


def test_simulate_refuses_a_step_above_the_limit(tmp_path):
    line = refused(WSCC + ["--dt", "0.03", "--out", "x.csv"], tmp_path, "dt", "stability limit", "mode")
    assert "0.03" in line


def test_environment_dt_above_the_limit_is_refused():
    from dgenv.envs import make_parallel

    with pytest.raises(ValueError, match=r"dt: 0\.04 s is above .*ieee37_3mt"):
        env = make_parallel("ieee37_3mt", dt=0.04, control_interval=0.04, obs_sample_period=0.04, horizon=4.0)
        env.reset(seed=0)


def test_simulate_prints_the_verdict_and_exits_by_it(tmp_path):
    rc, out, err = dgenv(*WSCC, "--out", "s.csv", cwd=tmp_path)
    assert rc == 0 and "wscc9: stable;" in out, (out, err)
    # the trip of line 4-5 islands MT1 and MT2 from the grid: their frequency falls out of the band
    rc, out, err = dgenv("simulate", "ieee37_3mt", "--fault", "line=4-5", "--t-fault", "0.1", "--t-clear", "0.2",
                         "--t-end", "6", "--out", "i.csv", cwd=tmp_path)
    assert rc == 3, (out, err)
    assert "unstable: islanded: MT1, MT2 at 53." in out and "Hz" in out
    assert "Traceback" not in err
    rc, out, _ = dgenv("simulate", "--help")
    assert rc == 0 and "exit codes: 0" in out and "3 it is not" in out
