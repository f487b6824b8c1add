"""The command line explains itself: refused inputs exit 2 with one line naming the problem, no
traceback and no file left behind; a run's verdict sets the exit code (0 stable, 3 not)."""

import contextlib
import io
import subprocess
import sys
import warnings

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


def test_run_refuses_an_end_between_two_steps():
    sim = Simulator(load_case("wscc9"), dt=0.005)
    with pytest.raises(ValueError, match=r"t_end = 0\.0125 s is not a whole number of steps .*0\.01 s and 0\.015 s"):
        sim.run(0.0125)
    assert sim.t == 0.0                            # nothing ran
    sim.run(0.015)
    assert sim.t == pytest.approx(0.015)


def test_set_param_refuses_a_lag_too_fast_for_the_step():
    sim = Simulator(load_case("ieee37_3mt"), batch=2, record="none")
    before = sim.get_param("IEEEST", "PSS_MT1", "T6").copy()
    fast = 0.5 * sim.dt / 2.785
    with pytest.raises(ValueError, match=r"IEEEST\.T6 = .* of MT1 is too fast for the step dt"):
        sim.set_param("IEEEST", "PSS_MT1", "T6", [0.05, fast])
    assert (sim.get_param("IEEEST", "PSS_MT1", "T6") == before).all()     # nothing half-written
    sim.set_param("IEEEST", "PSS_MT1", "T6", 2.0 * sim.dt / 2.785)          # slow enough: accepted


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
    # ended at 3 s the island is still inside the band (57.3 Hz) but falling: not called stable
    rc, out, err = dgenv("simulate", "ieee37_3mt", "--fault", "line=4-5", "--t-fault", "0.1", "--t-clear", "0.2",
                         "--t-end", "3", "--out", "i3.csv", cwd=tmp_path)
    assert rc == 3 and "MT1, MT2 at 57." in out and "frequency drifting at -1." in out, (out, err)
    rc, out, _ = dgenv("simulate", "--help")
    assert rc == 0 and "exit codes: 0" in out and "3 it is not" in out


@pytest.mark.parametrize("extra, needles", [
    (["--t-end", "inf"], ["--t-end", "finite", "inf"]),
    (["--t-end", "1e7"], ["--t-end", "GiB of memory", "available"]),
    (["--load-scale", "10"], ["--load-scale 10", "power flow did not converge"]),
    (["--out", "adir"], ["--out adir", "is a directory"]),
    (["--plot", "adir"], ["--plot adir", "is a directory"]),
    (["--dt", "0.007"], ["--t-end 0.3", "not a whole number of steps", "0.294 s or 0.301 s"]),
])
def test_simulate_refusals(tmp_path, extra, needles):
    (tmp_path / "adir").mkdir()
    args = dict(zip(WSCC[2::2], WSCC[3::2]))
    args.update({"--out": "x.csv"}, **dict(zip(extra[::2], extra[1::2])))
    refused(WSCC[:2] + [x for kv in args.items() for x in kv], tmp_path, *needles)


@pytest.mark.parametrize("argv, needles", [
    (["case", "show", "adir"], ["adir", "is a directory"]),
    (["simulate", "adir"] + WSCC[2:] + ["--out", "x.csv"], ["adir", "is a directory"]),
    (["cct", "wscc9", "--max-clear", "-1", "--out", "c.csv"], ["--max-clear", "-1"]),
    (["eig", "wscc9", "--csv", "adir"], ["--csv adir", "is a directory"]),
])
def test_other_refusals(tmp_path, argv, needles):
    (tmp_path / "adir").mkdir()
    refused(argv, tmp_path, *needles)


def test_plot_goes_to_exactly_the_path_given(tmp_path):
    rc, out, err = dgenv(*WSCC, "--out", "x.csv", "--plot", "new/sub/figure", cwd=tmp_path)
    assert rc == 0, err
    png = tmp_path / "new" / "sub" / "figure"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"           # no suffix added, parents created
    assert sorted(p.name for p in png.parent.iterdir()) == ["figure"]
    assert "wrote new/sub/figure" in out


def test_ctrl_c_prints_one_line_and_exits_130(tmp_path, monkeypatch, capsys):
    """Ctrl-C during a run (the second kernel call of a simulate raising KeyboardInterrupt, as
    SIGINT does between the pieces): one line, exit 130, no output file. In-process, so the
    interrupt lands mid-run however fast the machine is."""
    from dgenv import cli
    from dgenv.sim import engine

    calls = {"n": 0}
    advance = engine.Simulator.advance

    def interrupted(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return advance(self, *args, **kwargs)

    monkeypatch.setattr(engine.Simulator, "advance", interrupted)
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["simulate", "wscc9", "--fault", "line=7-5", "--t-fault", "0.1", "--t-clear", "0.15",
                   "--clear-mode", "trip", "--t-end", "10", "--out", "long.csv"])
    err = capsys.readouterr().err
    assert calls["n"] == 2, "the run never reached its second piece"
    assert rc == 130
    assert err.strip() == "dgenv: interrupted"
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_in_benchmark_says_it_starts_afresh(tmp_path, monkeypatch, capsys):
    from dgenv import cli, policy_benchmark

    calls = {"n": 0}
    evaluate = policy_benchmark.evaluate

    def interrupted(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return evaluate(*args, **kwargs)

    monkeypatch.setattr(policy_benchmark, "evaluate", interrupted)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "keep.txt").write_text("x")
    rc = cli.main(["benchmark", "ieee37_3mt_v0", "--policies", "all-trip,fixed-pss", "--n", "2", "--out", "old",
                   "--headroom", "none", "--quiet"])
    err = capsys.readouterr().err
    assert calls["n"] == 2 and rc == 130
    assert err.strip() == ("dgenv: interrupted; old is unchanged (the benchmark writes its files once every policy "
                           "has run): run it again to start afresh")
    assert [p.name for p in (tmp_path / "old").iterdir()] == ["keep.txt"]


def _wscc9_variant(tmp_path, edit):
    """A copy of wscc9 changed by ``edit(dict)``, written to ``tmp_path/variant.json``."""
    import json

    data = load_case("wscc9").to_dict()
    edit(data)
    path = tmp_path / "variant.json"
    path.write_text(json.dumps(data))
    return path


def _add_isolated_bus(data):
    bus = dict(data["Bus"][-1], idx=99, name="99")
    data["Bus"].append(bus)


def _negative_x(data):
    data["Line"][0]["x"] = -0.085


def test_unconnected_bus_is_named(tmp_path):
    path = _wscc9_variant(tmp_path, _add_isolated_bus)
    with pytest.raises(ValueError, match=r"bus 99 not connected to the slack bus 1"):
        DynamicSystem(load_case(path))
    refused(["case", "show", path.name], tmp_path, "bus 99", "not connected")


def test_negative_line_reactance_warns(tmp_path):
    path = _wscc9_variant(tmp_path, _negative_x)
    with pytest.warns(UserWarning, match=r"Line\[L4-5\]\.x: negative series reactance -0\.085 pu"):
        load_case(path)
    with pytest.warns(UserWarning) as record:
        load_case("wscc9")
        warnings.warn("sentinel")
    assert [str(w.message) for w in record] == ["sentinel"]       # a shipped case gives no warning
    rc, out, err = dgenv("case", "show", path.name, cwd=tmp_path)
    assert rc == 0 and "power flow converged" in out
    assert err.strip() == "dgenv: warning: wscc9: Line[L4-5].x: negative series reactance -0.085 pu " \
                          "(a series capacitor?); check the sign"


def test_help_loads_no_heavy_module():
    code = ("import sys\nimport dgenv.cli\nassert 'torch' not in sys.modules\n"
            "try:\n    dgenv.cli.main(['--help'])\nexcept SystemExit:\n    pass\n"
            "heavy = {'torch', 'numba', 'gymnasium', 'matplotlib'} & set(sys.modules)\n"
            "assert not heavy, heavy\nprint('light')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.endswith("light\n"), p.stderr
    assert "tune-time-only" in p.stdout and "classifier" in p.stdout


def test_lazy_commands_are_listed_with_their_own_help():
    import argparse
    import importlib

    from dgenv.cli import EXTERNAL_COMMANDS, _parse_fault

    for name, (module, help_) in EXTERNAL_COMMANDS.items():
        sub = argparse.ArgumentParser().add_subparsers()
        mod = importlib.import_module(f"dgenv.{module}")
        mod.add_cli(sub, _parse_fault) if name == "design" else mod.add_cli(sub)
        assert {a.dest: a.help for a in sub._choices_actions}.get(name) == help_, name


@pytest.mark.parametrize("command, shown", [
    ("simulate", ["(default: trip)", "(default: 1.0)", "(default: 0)"]),
    ("cct", ["(default: trip,keep)", "(default: 1.0)", "(default: 3.0)"]),
    ("case", ["(default: andes)"]),
])
def test_help_shows_defaults(command, shown):
    from dgenv.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(buf.getvalue().split())
    for needle in shown:
        assert needle in text, (needle, text)


def test_reproduce_help_lists_every_study():
    """``dgenv reproduce --help`` names each study of ``dgenv.reproduce.STUDIES`` with a line of
    its own (the list the help shows is kept in step with the studies)."""
    from dgenv.cli import STUDY_HELP
    from dgenv.reproduce import STUDIES

    assert set(STUDY_HELP) == set(STUDIES)
    rc, out, err = dgenv("reproduce", "--help")
    assert rc == 0
    for name in STUDIES:
        assert any(line.split()[:1] == [name] for line in out.splitlines()), name
