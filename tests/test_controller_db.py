"""Controller database: Appendix E fallback, schema checks, atomic resumable builds."""

import json
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import pytest

from dgenv.baselines.controller_db import (
    ControllerDB,
    build_database,
    design_class,
    keep_or_replace,
    neighbour_settings,
    own_settings,
    seed_candidates,
)
from dgenv.scenarios import Scenario, fault, system_for

PSS = {"KS": 2.0, "T1": 0.2, "T2": 0.05, "T3": 0.2, "T4": 0.05, "T5": 5.0, "T6": 5.0, "u": 1.0}


def test_lookup_follows_the_appendix_e_fallback():
    db = ControllerDB("ieee37_3mt")
    db.put((4, 5), 2, {"MT1": PSS, "MT2": dict(PSS, KS=3.0)}, 0.01, {"method": "test"})
    db.put((4, 5), 1, {"MT1": dict(PSS, KS=7.0)}, 0.02, {"method": "test"})
    assert db.lookup("MT1", (4, 5), 2) == (PSS, 2)                     # exact class
    assert db.lookup("MT1", (5, 4), 2)[1] == 2                         # either direction of the line
    assert db.lookup("MT1", (4, 5), 0) == (dict(PSS, KS=7.0), 1)      # pages 0, 1, 2 ... in order
    assert db.lookup("MT2", (4, 5), 1) == (dict(PSS, KS=3.0), 2)
    assert db.lookup("MT3", (4, 5), 0) is None                        # MT3 lacks a controller
    db.forget("MT1", (4, 5), 1)
    assert db.lookup("MT1", (4, 5), 1) == (PSS, 2)


def test_round_trip_and_schema_errors(tmp_path):
    db = ControllerDB("ieee37_3mt")
    db.put((1, 2), 0, {"MT1": PSS}, 0.5, {"method": "test"})
    p = tmp_path / "db.json"
    db.save(p)
    back = ControllerDB.load(p)
    assert back.entries == db.entries and back.case == "ieee37_3mt"
    d = json.loads(p.read_text())
    d["schema_version"] = 7
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="schema_version"):
        ControllerDB.load(p)
    d["schema_version"] = 1
    d["entries"]["1-2/0"].pop("J")
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="'J'"):
        ControllerDB.load(p)
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not JSON"):
        ControllerDB.load(p)
    with pytest.raises(ValueError, match="code"):
        db.put((1, 2), 9, {"MT1": PSS}, 0.5, {})
    assert not list(tmp_path.glob("*.tmp"))


BUILD = """
import sys
from dgenv.baselines.controller_db import build_database
build_database("ieee37_3mt", sys.argv[1], lines=[(4, 5), (8, 9), (12, 26), (6, 7)], codes=(0,), gens=["MT1"],
               progress=False, n_particles=4, max_iter=3, stall_iter=3, t_end=3.0)
"""


def test_a_killed_build_resumes_where_it_stopped(tmp_path):
    path = tmp_path / "db.json"
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    proc = subprocess.Popen([sys.executable, "-c", BUILD, str(path)], env=env)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if path.exists() and len(ControllerDB.load(path)) >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = ControllerDB.load(path)                      # a complete file, whatever the moment of the kill
    assert 1 <= len(first) < 4                           # killed mid-way
    done = dict(first.entries)
    db = build_database("ieee37_3mt", path, lines=[(4, 5), (8, 9), (12, 26), (6, 7)], codes=(0,), gens=["MT1"],
                        progress=False, n_particles=4, max_iter=3, stall_iter=3, t_end=3.0)
    assert sorted(db.keys()) == ["12-26/0", "4-5/0", "6-7/0", "8-9/0"]
    for k, e in done.items():
        assert db.entries[k] == e                          # resumed, not redone
    e = db.entries["8-9/0"]
    assert e["provenance"]["method"] == "gpso" and e["provenance"]["scenario"]["disturbances"][0]["a"] == 8
    assert set(e["gens"]) <= {"MT1"}


def test_database_cli_build_and_show(tmp_path, capsys):
    from dgenv.cli import main

    p = tmp_path / "db.json"
    assert main(["database", "build", str(p), "--case", "ieee37_3mt", "--lines", "4-5", "--gens", "MT1",
                 "--particles", "4", "--iters", "2"]) == 0
    assert main(["database", "show", str(p)]) == 0
    assert "4-5/0" in capsys.readouterr().out
    assert main(["database", "build", str(p), "--case", "ieee37_3mt", "--lines", "4+5"]) == 2


def test_keep_or_replace_stores_gpso_only_when_it_beats_the_incumbent():
    res = lambda J, feasible=True: SimpleNamespace(J=J, feasible=feasible, constraints={"min_damping": 0.05})  # noqa
    assert keep_or_replace(res(1.0), 2.0, "x")[0] == "gpso"
    assert keep_or_replace(res(1.0), None, "x")[0] == "gpso"             # the incumbent itself infeasible
    use, why = keep_or_replace(res(2.0), 2.0, "the case's own PSS settings")   # a tie is no improvement
    assert use == "incumbent" and "not below" in why and "2" in why
    use, why = keep_or_replace(res(None, False), 2.0, "x")
    assert use == "incumbent" and "damping check" in why
    assert keep_or_replace(res(None, False), None, "x")[0] is None


# A swarm of 2 particles, 1 generation, unseeded: with seed 5 its best (Ks 5.7, gamma 0.63,
# sigma 5.2) is feasible but 36 % worse than the case's own PSS; with seed 1 no particle passes
# the checks.
TINY = dict(n_particles=2, max_iter=1, stall_iter=1)


def test_a_class_whose_gpso_result_is_no_better_stores_the_incumbent(tmp_path):
    own = own_settings(system_for("ieee37_2mt").case, ["MT1"])
    assert own == {"MT1": {"KS": 1.0, "T1": 0.2, "T2": 0.05, "T3": 0.2, "T4": 0.05, "u": 1.0}}
    settings, J, prov = design_class("ieee37_2mt", (30, 31), 0, ["MT1"], seed=5, seeding="none", **TINY)
    assert prov["method"] == "incumbent" and settings == own and J == prov["J_case_settings"]
    assert prov["gpso"]["feasible"] and prov["gpso"]["J"] > J and "not below" in prov["reason"]
    assert prov["damping"] == pytest.approx(prov["damping_case_settings"]) and prov["damping"] > 0.05
    assert prov["seeding"] == "none" and prov["seeds"] == 0
    settings, J, prov = design_class("ieee37_2mt", (30, 31), 0, ["MT1"], seed=1, seeding="none", **TINY)
    assert prov["method"] == "incumbent" and settings == own and not prov["gpso"]["feasible"]
    assert "small-signal damping" in prov["reason"]
    path = tmp_path / "db.json"
    db = build_database("ieee37_2mt", path, lines=[(30, 31)], gens=["MT1"], progress=False, seed=5,
                        seeding="none", **TINY)
    e = ControllerDB.load(path).entries["30-31/0"]
    assert e["provenance"]["method"] == "incumbent" and e["gens"] == own and db.meta["design"]["min_damping"] == 0.05
    assert db.lookup("MT1", (30, 31), 0) == (own["MT1"], 0)
    with pytest.raises(ValueError, match="min_damping"):          # resuming it without the check
        build_database("ieee37_2mt", path, lines=[(30, 31)], gens=["MT1"], progress=False, min_damping=None, **TINY)
    with pytest.raises(ValueError, match="min_damping"):
        design_class("ieee37_2mt", (30, 31), 0, ["MT1"], min_damping=-0.01, **TINY)


def test_a_seeded_class_design_always_holds_a_feasible_particle():
    """Seeded with the incumbent (the default), the 2-particle swarm whose random particles all
    fail the checks (seed 1, above) is feasible, and its result is never worse than the
    incumbent: a tie within J_RTOL stores the incumbent, not a copy of it as a GPSO design."""
    own = own_settings(system_for("ieee37_2mt").case, ["MT1"])
    for seed in (1, 5):
        settings, J, prov = design_class("ieee37_2mt", (30, 31), 0, ["MT1"], seed=seed, **TINY)
        assert prov["seeding"] == "incumbent" and prov["seeds"] == 1
        assert prov["method"] == "incumbent" and settings == own and "not below" in prov["reason"]
        assert prov["gpso"]["feasible"] and prov["gpso"]["J"] == pytest.approx(J, rel=1e-9)
        assert prov["gpso"]["x"] == pytest.approx([1.0, 4.0, 10.0])     # the case's KS 1, T1/T2 = 4, sigma 10
    with pytest.raises(ValueError, match="seeding"):
        design_class("ieee37_2mt", (30, 31), 0, ["MT1"], seeding="all", **TINY)


def test_neighbour_seeds_are_the_adjacent_classes_stored_settings():
    db = ControllerDB("ieee37_3mt")
    for ln, ks in (((4, 5), 2.0), ((5, 6), 3.0), ((8, 9), 4.0), ((3, 4), 2.0)):
        db.put(ln, 0, {"MT1": dict(PSS, KS=ks), "MT2": dict(PSS, KS=ks)}, 0.01, {"method": "test"})
    db.put((6, 7), 0, {"MT1": dict(PSS, KS=9.0)}, 0.01, {"method": "test"})          # lacks MT2
    db.put((5, 6), 1, {"MT1": dict(PSS, KS=8.0), "MT2": PSS}, 0.01, {"method": "test"})  # another code
    near = neighbour_settings(db, (4, 5), 0, ["MT1", "MT2"])
    assert [n["MT1"]["KS"] for n in near] == [3.0, 2.0]        # 5-6, then 3-4, in the order stored
    assert [n["MT1"]["KS"] for n in neighbour_settings(db, (6, 7), 0, ["MT1"])] == [3.0]
    assert neighbour_settings(db, (4, 5), 0, ["MT1", "MT2"], limit=1) == near[:1]
    case = system_for("ieee37_3mt").case
    cands = seed_candidates(case, "neighbours", near)
    assert cands[0] is None and cands[1] == {"IEEEST": {"PSS_MT1": {k: v for k, v in dict(PSS, KS=3.0).items()
                                                                    if k != "u"},
                                                        "PSS_MT2": {k: v for k, v in dict(PSS, KS=3.0).items()
                                                                    if k != "u"}}}
    assert seed_candidates(case, "incumbent", near) == [None] and seed_candidates(case, "none", near) == []


def test_the_global_agent_keeps_the_settings_in_force_when_gpso_does_not_beat_them():
    from dgenv.agents_reference.global_agent import GlobalControlAgent

    s = Scenario("ieee37_2mt/test-db/k", "ieee37_2mt", (fault(30, 31, 0.1, 0.25, "keep"),))
    reports = {"MT1": {"unknown": True, "found": None}, "MT2": {"unknown": False, "found": None}}
    db = ControllerDB("ieee37_2mt")
    rec = GlobalControlAgent("ieee37_2mt", db, seed=5, seeded=False, **TINY).learn(s, reports, {})
    assert rec["stored"] == "incumbent" and rec["J"] > rec["J_before"] and "kept the settings in force" in rec["action"]
    e = db.entries["30-31/0"]
    assert e["provenance"]["method"] == "incumbent" and e["J"] == rec["J_before"]
    assert e["gens"] == own_settings(system_for("ieee37_2mt").case, ["MT1"])
    assert rec["seeds"] == 0
    # seeded (the default), the swarm starts at the settings in force: a tie at worst
    db = ControllerDB("ieee37_2mt")
    rec = GlobalControlAgent("ieee37_2mt", db, seed=1, **TINY).learn(s, reports, {})
    assert rec["seeds"] == 1 and rec["stored"] == "incumbent" and rec["J"] == pytest.approx(rec["J_before"], rel=1e-9)
    # the stored setting in force (the first database's oscillating one) fails the check: GPSO's wins
    osc = {"KS": 17.92010136948538, "T1": 0.18048367850073546, "T2": 0.03847685564773186,
           "T3": 0.18048367850073546, "T4": 0.03847685564773186, "u": 1.0}
    db = ControllerDB("ieee37_2mt")
    db.put((30, 31), 0, {"MT1": osc}, 1e-6, {"method": "test"})
    reports["MT1"] = {"unknown": False, "found": ((30, 31), 0)}
    rec = GlobalControlAgent("ieee37_2mt", db, seed=5, seeded=False, **TINY).learn(s, reports, {"MT1": True})
    assert rec["J_before"] is None and rec["stored"] == "gpso" and rec["J"] is not None
    assert db.entries["30-31/0"]["gens"]["MT1"]["KS"] != osc["KS"]
    # seeded: the setting in force (rejected by the check) and the case's own PSS (feasible)
    db = ControllerDB("ieee37_2mt")
    db.put((30, 31), 0, {"MT1": osc}, 1e-6, {"method": "test"})
    rec = GlobalControlAgent("ieee37_2mt", db, seed=1, **TINY).learn(s, reports, {"MT1": True})
    assert rec["seeds"] == 2 and rec["J_before"] is None and rec["stored"] == "gpso" and rec["J"] is not None


def test_database_cli_rejects_a_negative_minimum_damping(tmp_path, capsys):
    from dgenv.cli import main

    assert main(["database", "build", str(tmp_path / "db.json"), "--case", "ieee37_2mt", "--lines", "30-31",
                 "--gens", "MT1", "--particles", "2", "--iters", "1", "--min-damping", "-0.05"]) == 2
    assert "min_damping" in capsys.readouterr().err
