"""The options table (``dgenv.envs.options``) is the one source of the environments' options.

- ``docs/environments.md``'s options table is the generated one (``scripts/env_docs.py``);
- the environments' defaults, ``_OPTIONS`` and the v1 rules agree with the table;
- every option is accepted by the kinds the table names, and a bad value raises the error that
  names the field (the messages are pinned);
- every task module's docstring (v0 and v1) has the cartpole-style sections, lists every option
  of its version, and gives the agents and space sizes of the environment it documents;
  ``help(parallel_env)`` shows the same text.
"""
from __future__ import annotations

import dataclasses
import importlib
import pydoc
import re
import subprocess
import sys
from pathlib import Path

import pytest

import dgenv.envs as E
from dgenv.cases.profiles import PROFILES
from dgenv.envs import options as O
from dgenv.envs.core import EnvConfig
from dgenv.envs.cost_reward import default_reward_scale
from dgenv.envs.defaults import CASE_BUS_TIE
from dgenv.envs.dg_parallel import _OPTIONS
from dgenv.envs.reward import CASE_W_SPEED, RewardWeights
from dgenv.envs.task_docs import SECTIONS, spaces_of
from dgenv.envs.vector import DGVectorEnv

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import env_docs  # noqa: E402

CASES = tuple(E.ENVS)
TASKS = [(c, v) for c in CASES for v in (0, 1)]

# a valid non-default value of every option, and a bad one with the error it raises
GOOD = {"scenarios": "val", "action_mode": "continuous", "settings": None, "initial_setting": 0,
        "continuous_bounds": {"IEEEST": (("Ks", 0.0, 10.0), ("gamma", 0.1, 10.0), ("sigma", 1.0, 12.0))},
        "control_interval": 0.04, "horizon": 2.0, "max_cycles": 10, "obs_window": 3, "obs_sample_period": 0.01,
        "emergency_obs": True, "allow_reconnect": True, "allow_disconnect": False, "isolate": False,
        "reconnect_delay": 0.2, "v_collapse": 0.4, "t_collapse": 0.5, "los_deg": 170.0, "f_limits_hz": None,
        "t_freq": 0.2, "agent_death": False, "failure_shared": True, "dt": 0.001, "num_threads": 1,
        "w_speed": 100.0, "w_disconnect": 2.0, "w_offline": 0.5, "w_voltage": 1.0, "w_instability": 5.0,
        "reward_scale": 0.1, "render_mode": "rgb_array", "num_envs": 2, "max_episode_steps": 5}
NEEDS = {"failure_shared": {"agent_death": False}}     # options a GOOD value needs beside it (v0)
BAD = {"scenarios": (5, ValueError, "scenarios: expected None, a set name, a Scenario or a list of them, got int"),
       "action_mode": ("x", ValueError, "action_mode: must be one of ('discrete', 'continuous'), got 'x'"),
       "settings": (7, ValueError, "settings: expected a dict, a SettingsTable or a JSON file path, got int"),
       "initial_setting": (-1, ValueError, "initial_setting: must be >= 0, got -1"),
       "continuous_bounds": ({"X": ()}, ValueError,
                             "continuous_bounds: unknown model 'X' (models: ['IEEEST', 'SOFC'])"),
       "control_interval": (0, ValueError, "control_interval: must be > 0.0, got 0"),
       "horizon": (-1, ValueError, "horizon: must be > 0.0, got -1"),
       "max_cycles": (0, ValueError, "max_cycles: must be a positive integer (control intervals), got 0"),
       "obs_window": (0, ValueError, "obs_window: must be >= 1, got 0"),
       "obs_sample_period": (0.03, ValueError, "control_interval (0.02 s) must be a positive multiple of "
                                               "obs_sample_period (0.03 s)"),
       "emergency_obs": (1, ValueError, "emergency_obs: must be True or False, got 1"),
       "allow_reconnect": (1, ValueError, "allow_reconnect: must be True or False, got 1"),
       "allow_disconnect": ("no", ValueError, "allow_disconnect: must be True or False, got 'no'"),
       "isolate": (1, ValueError, "isolate: must be True or False, got 1"),
       "reconnect_delay": (-1, ValueError, "reconnect_delay: must be >= 0.0, got -1"),
       "v_collapse": (3, ValueError, "v_collapse: must be <= 2.0, got 3"),
       "t_collapse": (0, ValueError, "t_collapse: must be > 0.0, got 0"),
       "los_deg": (0, ValueError, "los_deg: must be > 0.0, got 0"),
       "f_limits_hz": ((62, 56), ValueError, "f_limits_hz: must be None or (low, high) Hz with 0 < low < high, "
                                             "got (62, 56)"),
       "t_freq": (0, ValueError, "t_freq: must be > 0.0, got 0"),
       "agent_death": (0, ValueError, "agent_death: must be True or False, got 0"),
       "failure_shared": (1, ValueError, "failure_shared: must be True or False, got 1"),
       "dt": (1.0, ValueError, "dt: must be <= 0.05, got 1.0"),
       "num_threads": (0, ValueError, "num_threads: must be >= 1, got 0"),
       "w_speed": (-1, ValueError, "w_speed: must be a finite number >= 0, got -1"),
       "w_disconnect": (-1, ValueError, "w_disconnect: must be a finite number >= 0, got -1"),
       "w_offline": ("a", ValueError, "w_offline: must be a finite number >= 0, got 'a'"),
       "w_voltage": (float("nan"), ValueError, "w_voltage: must be a finite number >= 0, got nan"),
       "w_instability": (-2, ValueError, "w_instability: must be a finite number >= 0, got -2"),
       "reward_scale": (-1, ValueError, "reward_scale: must be a finite number > 0 (kWh per reward unit), got -1"),
       "render_mode": ("foo", ValueError, "render_mode: must be None or one of ('human', 'rgb_array'), got 'foo'"),
       "num_envs": (0, ValueError, "num_envs: must be a positive integer, got 0"),
       "max_episode_steps": (0, ValueError, "max_episode_steps: must be None or a positive integer (steps), got 0")}


def _build(kind: str, case: str, version: int, **options):
    info = (E.ENVS if version == 0 else E.ENVS_V1)[case]
    if kind == "parallel":
        return E.make_parallel(info.name, **options)
    if kind == "centralised":
        from dgenv.envs.centralised import CentralisedEnv
        from dgenv.envs.v1 import CentralisedEnvV1

        return (CentralisedEnv if version == 0 else CentralisedEnvV1)(case, **options)
    from dgenv.envs.v1 import DGVectorEnvV1

    return (DGVectorEnv if version == 0 else DGVectorEnvV1)(case, **{"num_envs": 1, **options})


# ---------------- the docs table ----------------
def test_docs_table_is_the_generated_table():
    text = env_docs.DOCS.read_text(encoding="utf-8")
    _, table, _ = env_docs.split(text)
    assert table == O.markdown_table(), "docs/environments.md's options table is stale: run scripts/env_docs.py"
    assert env_docs.rewrite(text) == text
    names = re.findall(r"^\| `(\w+)` \|", table, re.M)
    assert names == [o.name for o in O.OPTIONS]


def test_env_docs_check_fails_on_a_stale_table(tmp_path, monkeypatch):
    text = env_docs.DOCS.read_text(encoding="utf-8")
    stale = tmp_path / "environments.md"
    stale.write_text(text.replace("| `los_deg` | float | `180.0` |", "| `los_deg` | float | `90.0` |"))
    monkeypatch.setattr(env_docs, "DOCS", stale)
    monkeypatch.setattr(env_docs, "ROOT", tmp_path)
    assert env_docs.main(["--check"]) == 1
    assert env_docs.main([]) == 0 and stale.read_text() == text
    assert env_docs.main(["--check"]) == 0
    with pytest.raises(ValueError, match="marker"):
        env_docs.split(text.replace(env_docs.END, ""))


def test_env_docs_script_runs():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "env_docs.py"), "--check"], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


# ---------------- the code reads the table ----------------
def test_defaults_of_the_config_and_the_weights_are_the_tables():
    fields = {f.name: f.default for f in dataclasses.fields(EnvConfig)}
    config_options = [n for n in O.DEFAULTS if n in fields and fields[n] is not dataclasses.MISSING]
    assert len(config_options) == 22
    for name in config_options:
        assert fields[name] == O.DEFAULTS[name], name
    for name, f in RewardWeights.__dataclass_fields__.items():
        assert f.default == O.DEFAULTS[name], name
    assert O.BY_NAME["w_speed"].per_case_defaults() == CASE_W_SPEED
    for case in CASES:
        assert O.BY_NAME["reward_scale"].default_for(1, case) == f"`{default_reward_scale(case)!r}`"
    assert default_reward_scale("no_such_case") == O.DEFAULTS["reward_scale"]


def test_make_config_options_are_the_v0_options_every_kind_takes():
    assert _OPTIONS == O.accepted(version=0, kind="parallel")[:len(_OPTIONS)]
    assert set(O.accepted(version=0)) - set(_OPTIONS) == {"render_mode", "num_envs", "max_episode_steps"}
    assert set(O.accepted(version=1)) - set(O.accepted(version=0)) == {"reward_scale"}
    assert set(O.V0_ONLY) == {"failure_shared", *RewardWeights.__dataclass_fields__}


@pytest.mark.parametrize("case", CASES)
def test_v1_defaults_are_the_tables(case):
    env = E.make_parallel(f"{case}_v1")
    for name, v1 in O.V1_DEFAULTS.items():
        expect = v1 if name != "isolate" else (case in CASE_BUS_TIE)
        assert getattr(env.cfg, name) == expect, name
    v0 = E.make_parallel(f"{case}_v0")
    for name in _OPTIONS:
        if name in EnvConfig.__dataclass_fields__ and not O.BY_NAME[name].differs_in_v1():
            assert getattr(env.cfg, name) == getattr(v0.cfg, name), name
    assert O.BY_NAME["settings"].differs_in_v1() and env.core.table.source != "default" \
        or PROFILES[case].controller_db is None             # no controller database: the v0 table


# ---------------- every option accepted, every bad value named ----------------
def test_the_examples_cover_the_table():
    assert set(GOOD) == set(BAD) == set(O.BY_NAME)


@pytest.mark.parametrize("name", [o.name for o in O.OPTIONS])
def test_every_option_is_accepted_where_the_table_says(name):
    opt = O.BY_NAME[name]
    case = "ieee37_3mt"
    for version in O.VERSIONS:
        for kind in O.KINDS:
            if version in opt.versions and kind in opt.kinds:
                extra = NEEDS.get(name, {}) if version == 0 else {}
                env = _build(kind, case, version, **{name: GOOD[name]}, **extra)
                cfg = env.cfg if kind != "centralised" else env.par.cfg
                if name in EnvConfig.__dataclass_fields__ and name not in ("settings", "scenarios"):
                    assert getattr(cfg, name) == GOOD[name]
                env.close()
            elif kind != "vector" or name != "render_mode":         # the vector env takes render_mode=None
                with pytest.raises(TypeError, match=name):
                    _build(kind, case, version, **{name: GOOD[name]})


@pytest.mark.parametrize("name", [o.name for o in O.OPTIONS])
def test_a_bad_value_raises_the_error_naming_the_field(name):
    opt = O.BY_NAME[name]
    value, exc, message = BAD[name]
    for version in opt.versions:
        kind = "parallel" if "parallel" in opt.kinds else opt.kinds[0]
        with pytest.raises(exc) as err:
            _build(kind, "ieee37_3mt", version, **{name: value})
        assert str(err.value) == message
        assert name in message


def test_a_misspelt_option_lists_the_table():
    with pytest.raises(TypeError) as err:
        E.make_parallel("ieee37_3mt_v0", horizn=1.0)
    assert str(err.value) == f"unknown environment option(s) ['horizn']; options: {', '.join(_OPTIONS)}"


# ---------------- the task docstrings ----------------
def _module(case, version):
    return importlib.import_module(f"dgenv.envs.{case}_v{version}")


@pytest.mark.parametrize("case,version", TASKS)
def test_module_docstring_has_the_sections_and_every_option(case, version):
    doc = _module(case, version).__doc__
    heads = re.findall(r"^## (.+)$", doc, re.M)
    assert heads == list(SECTIONS)
    args = doc.split("## Arguments", 1)[1].split("## Version History", 1)[0]
    listed = re.findall(r"^\| `(\w+)` \|", args, re.M)
    assert listed == list(O.accepted(version=version))
    for name in set(O.BY_NAME) - set(listed):
        assert version not in O.BY_NAME[name].versions
    history = doc.split("## Version History", 1)[1]
    assert "v0:" in history and "v1:" in history and "section" in history


@pytest.mark.parametrize("case,version", TASKS)
def test_help_of_parallel_env_shows_the_sections(case, version):
    text = pydoc.render_doc(_module(case, version).parallel_env, renderer=pydoc.plaintext)
    for name in SECTIONS:
        assert f"## {name}" in text
    for name in O.accepted(version=version):
        assert f"`{name}`" in text
    assert _module(case, version).__doc__ in _module(case, version).parallel_env.__doc__


@pytest.mark.filterwarnings("ignore:.*out of date")
@pytest.mark.parametrize("case,version", TASKS)
def test_docstring_spaces_and_agents_are_the_environments(case, version):
    mod = _module(case, version)
    s = spaces_of(case, version)
    env = mod.parallel_env()
    agents = env.possible_agents
    assert s["agents"] == agents
    assert {repr(env.action_space(a)) for a in agents} == {s["action"].replace(",", "")
                                                           if "Multi" in s["action"] else s["action"]}
    assert {env.observation_space(a).shape for a in agents} == {(s["obs"],)}
    assert env.state_space.shape == (s["state"],)
    assert env.core.table.k == s["K"]
    cont = mod.parallel_env(action_mode="continuous")
    assert {a: cont.action_space(a).shape[0] for a in agents} == s["continuous"]
    assert {a: cont.observation_space(a).shape[0] for a in agents} == s["obs_continuous"]
    assert cont.state_space.shape == (s["state_continuous"],)
    import gymnasium as gym

    g = gym.make(mod.INFO.gym_id)
    assert g.action_space.nvec.tolist() == [int(n) for n in re.findall(r"\d+", s["joint_action"])]
    g.close()
    doc = mod.__doc__
    assert f"`{s['action']}` per agent" in doc
    assert f"`Box(-10, 10, ({s['obs']},), float32)`" in doc
    assert f"has {s['state']} channels" in doc
    for a in agents:
        assert f"`{a}`" in doc
    assert env.observation_channels(agents[0])[-1] == "t_since"
    rows = re.findall(r"^\| ([\d-]+) \| `([^`]+)` \| (\d+) \|", doc, re.M)
    assert sum(int(n) for _, _, n in rows) == s["obs"]
