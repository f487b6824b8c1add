"""The case profiles (``dgenv/cases/profiles.py``) and the per-case tables derived from them.

Each table the package reads per case must say what the profiles say (the profile is the one
place a fact is written), ``profile`` must name the known cases for an unknown one, every file
a profile names must be shipped, and the profiles module must import nothing downstream of the
case data.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from dgenv.cases import profiles as P
from dgenv.cases.profiles import PROFILES, profile

ROOT = Path(__file__).resolve().parents[1]
CASES = tuple(PROFILES)
SHIPPED = ("ieee37_2mt", "ieee37_3mt", "ieee37_mt_sofc", "aens")   # the four, in the environments' order


def test_profiles_start_with_the_four_environment_cases_in_order():
    assert CASES[:4] == SHIPPED
    for case, p in PROFILES.items():
        assert p.case == case and profile(case) is p


def test_unknown_case_names_the_known_ones():
    with pytest.raises(ValueError) as err:
        profile("nope")
    msg = str(err.value)
    assert "'nope'" in msg and all(c in msg for c in CASES)


def test_profile_files_are_shipped():
    for case, p in PROFILES.items():
        files = p.files()
        assert files[0] == f"cases/data/{case}.json"
        for rel in files:
            assert (P.PACKAGE_DIR / rel).is_file(), f"{case}: {rel} missing"
    # the shipped data files of a case are all named by its profile
    named = {Path(f).name for p in PROFILES.values() for f in p.files()}
    data = P.PACKAGE_DIR / "data"
    shipped = {f.name for f in data.iterdir() if f.name.startswith(("classifier_", "controller_db_"))}
    assert shipped <= named, sorted(shipped - named)


def test_environment_tables():
    from dgenv.envs import defaults as D

    assert list(D.ENVS) == list(CASES) and list(D.ENVS_V1) == list(CASES)
    for case, p in PROFILES.items():
        for version, table in ((0, D.ENVS), (1, D.ENVS_V1)):
            info = table[case]
            assert (info.name, info.gym_id, info.case, info.title, info.version) == \
                (p.env_name(version), p.gym_id(version), case, p.title, version)
            assert not (ROOT / "dgenv" / "envs" / f"{info.name}.py").exists()      # made from the profile
        faults = [((d.disturbances[0].a, d.disturbances[0].b), d.disturbances[0].t_on, d.disturbances[0].t_off)
                  for d in D.default_scenarios(case)]
        assert faults == [f for f in p.default_faults for _ in ("trip", "keep")]
    assert D.CASE_BUS_TIE == {c: p.bus_tie for c, p in PROFILES.items() if p.bus_tie}
    assert {c: D.CASE_BUS_TIE.get(c) for c in SHIPPED} == {"ieee37_2mt": None, "ieee37_3mt": None,
                                                            "ieee37_mt_sofc": None, "aens": "TIE"}
    assert D.ENVS["ieee37_3mt"].gym_id == "dgenv/IEEE37-3MT-v0" and D.ENVS_V1["aens"].name == "aens_v1"


def test_reward_tables():
    from dgenv.envs import cost_reward, reward
    from dgenv.envs.options import DEFAULTS

    for case, p in PROFILES.items():
        w = reward.default_weights(case).w_speed
        assert w == (DEFAULTS["w_speed"] if p.w_speed is None else p.w_speed)
        assert cost_reward.default_reward_scale(case) == p.reward_scale == cost_reward.REWARD_SCALE[case]
    assert {c: reward.CASE_W_SPEED[c] for c in SHIPPED if c in reward.CASE_W_SPEED} == {"aens": 200.0}
    assert {c: cost_reward.REWARD_SCALE[c] for c in SHIPPED} == {"ieee37_2mt": 0.05, "ieee37_3mt": 0.05,
                                                                 "ieee37_mt_sofc": 0.05, "aens": 0.2}


def test_task_facts():
    from dgenv.envs.pss_table import database_path
    from dgenv.envs.task_docs import TASKS

    assert list(TASKS) == list(CASES)
    for case, p in PROFILES.items():
        t = TASKS[case]
        assert (t.agents, t.dgs, t.where, t.k_v1) == (p.agents, p.dgs, p.where, p.k_v1)
        assert t.pss_v1.startswith(p.pss_v1)
        assert (f"`{p.controller_db}`" in t.pss_v1) == (p.controller_db is not None)
        assert database_path(case).is_file() == (p.controller_db is not None)
        if p.controller_db:
            assert database_path(case).name == p.controller_db


def test_scenario_set_tables():
    from dgenv.scenario_sets import calibration, named, ood, store

    assert calibration.OPERATING_POINTS == {c: p.operating_points for c, p in PROFILES.items()}
    assert ood.OOD_POINTS == {c: p.ood_points for c, p in PROFILES.items()}
    assert ood.IN_RANGE_POINTS == {c: p.ood_in_range_points for c, p in PROFILES.items()}
    assert len(calibration.OPERATING_POINTS["ieee37_3mt"]) == 27 and len(calibration.OPERATING_POINTS["aens"]) == 10
    assert store.CASES == tuple(c for c, p in PROFILES.items() if p.scenario_sets)
    for case, p in PROFILES.items():
        assert calibration.NOMINAL in p.operating_points and calibration.NOMINAL in p.ood_in_range_points
        assert not set(p.ood_points) & set(p.operating_points)
        assert set(p.ood_in_range_points) <= set(p.operating_points)
        assert store.available_sets(case) == ("train", "val", "test", "test-ood") + p.named_sets
        for name in store.available_sets(case):
            assert Path(store.set_path(case, name)).is_file(), (case, name)
    for name in store.NAMED_SETS:
        owner = P.named_set_case(name)
        assert store.SET_CASES[name] == (owner,)
        if name in named.SECTION_FAULTS:
            assert named.SECTION_FAULTS[name][0] == owner
    assert sorted(store.NAMED_SETS) == sorted(n for p in PROFILES.values() for n in p.named_sets)
    assert store.SET_CASES["section-4.4.1"] == ("ieee37_2mt",) and store.SET_CASES["chapter-5"] == ("aens",)
    with pytest.raises(ValueError, match="named sets"):
        P.named_set_case("nope")


def test_speed_and_classifier_tables():
    from dgenv.baselines import classifier, classifier_data
    from dgenv.speed import environments

    assert environments.CASES == tuple(c for c, p in PROFILES.items() if p.speed_bench) == SHIPPED
    assert classifier_data.FEEDER_CASES[:3] == ("ieee37_2mt", "ieee37_3mt", "ieee37_mt_sofc")
    assert classifier_data.NETWORK_CASES[:1] == ("aens",)
    for case, p in PROFILES.items():
        rule = "table-b1" if case in classifier_data.FEEDER_CASES else "network"
        assert p.classifier_classes == rule
        for gen in p.classifier_agents:
            assert {a for a, _ in p.agents} >= {gen}
            for arch in P.SHIPPED_CLASSIFIER_ARCHS:
                path = classifier.shipped_path(case, gen, arch)
                assert path.name in p.classifier_files() and path.is_file()
    assert set(P.SHIPPED_CLASSIFIER_ARCHS) <= set(classifier.ARCHS)


def test_shipped_controller_databases():
    from dgenv.agents_reference.mas import SHIPPED_DB

    assert SHIPPED_DB == {c: p.controller_db for c, p in PROFILES.items() if p.controller_db}
    assert {c for c in SHIPPED if c in SHIPPED_DB} == {"ieee37_2mt", "ieee37_3mt", "aens"}


def test_profiles_import_only_the_standard_library():
    tree = ast.parse((ROOT / "dgenv" / "cases" / "profiles.py").read_text(encoding="utf-8"))
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {("." * node.level) + (node.module or "") for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom)}
    assert imported <= {"__future__", "dataclasses", "itertools", "pathlib"}, imported
