"""Controller database: Appendix E fallback, schema checks, atomic resumable builds."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from dgenv.baselines.controller_db import ControllerDB, build_database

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
