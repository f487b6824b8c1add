"""The reference multi-agent system: local agents classify, adapt and protect; the global agent learns."""

import numpy as np
import pytest

from dgenv.agents_reference import GlobalControlAgent, LCAConfig, LocalControlAgent, MASPolicy, mas_env, run_episode
from dgenv.agents_reference.local_agent import pss_to_3par
from dgenv.agents_reference.mas import shipped_database
from dgenv.baselines.classifier import load_shipped
from dgenv.baselines.controller_db import ControllerDB
from dgenv.scenarios import Scenario, fault, get_set

CASE = "ieee37_3mt"
GENS = ("MT1", "MT2", "MT3")


@pytest.fixture(scope="module")
def classifiers():
    return {g: load_shipped(CASE, g, "modern") for g in GENS}


def scn(a, b, ms, sid):
    return Scenario(f"{CASE}/test-agents/{sid}", CASE, (fault(a, b, 0.1, 0.1 + ms / 1000, "keep"),))


def test_local_agents_classify_and_apply_the_stored_setting(classifiers):
    s = scn(4, 5, 120, "g")
    env = mas_env(CASE, scenarios=(s,))
    db = shipped_database(CASE)
    pol = MASPolicy(env, db, classifiers)
    r = run_episode(env, pol, s.id)
    core = env.unwrapped.core
    for k, a in enumerate(GENS):
        rep = r["reports"][a]
        assert rep["t_on"] == pytest.approx(0.1, abs=0.003)           # onset found at the fault
        assert tuple(rep["line"]) == (4, 5) and rep["code"] == 0 and rep["found"] == ((4, 5), 0)
        stored = np.array(pss_to_3par(db.lookup(a, (4, 5), 0)[0]))
        lca = pol.lcas[a]
        assert np.allclose(lca.target, np.clip(stored, lca.lo, lca.hi))
    assert all(v == "stable" for v in r["verdict"].values()) and not any(r["les"].values())
    assert core is not None


def test_an_agent_without_a_stored_controller_keeps_its_own(classifiers):
    s = get_set("table-4.8", CASE)[3]                   # fault D: MT1 lacks a controller
    assert s.missing_controllers == ("MT1",)
    env = mas_env(CASE, scenarios=(s,))
    pol = MASPolicy(env, shipped_database(CASE), classifiers)
    r = run_episode(env, pol, s.id)
    assert r["reports"]["MT1"]["found"] is None and r["reports"]["MT1"]["unknown"]
    assert pol.lcas["MT1"].target is None and r["reports"]["MT2"]["found"] is not None


def test_a_persisting_violation_disconnects_the_dg(classifiers):
    bounds = (("Ks", 0.0, 20.0), ("gamma", 0.1, 10.0), ("sigma", 1.0, 12.0))
    lca = LocalControlAgent("MT1", ControllerDB(CASE), classifiers["MT1"], bounds, 8, 0.0025,
                            LCAConfig(t_persist=0.5))
    w = 8

    def obs(v, dw):
        o = np.zeros(4 * w + 1 + 3 + 1, dtype=np.float32)
        o[:w] = (v - 1.0) / 0.1
        o[w:2 * w] = dw / 0.01
        o[4 * w] = 1.0
        return o

    t, acts = 0.0, []
    for k in range(60):
        t = 0.02 * (k + 1)
        bad = t > 0.1
        acts.append(lca.act(obs(0.6 if bad else 1.0, 0.05 if bad else 0.0), t))
        if acts[-1][-1] > 0.5:
            break
    assert lca.state == "disconnected" and acts[-1][-1] == 1.0
    t_open = t
    assert 0.1 + 0.05 + 0.5 <= t_open + 1e-9 <= 0.1 + 0.05 + 0.5 + 0.06   # recorded, adapted, persisted 0.5 s
    assert all(a[-1] == 0.0 for a in acts[:-1])


def test_the_global_agent_learns_an_unknown_disturbance(classifiers, tmp_path):
    """Self-learning across episodes: the database lacks line 8-9; after one episode the
    global agent has designed it, and the next episode applies the new setting."""
    db = shipped_database(CASE)
    del db.entries["8-9/0"]
    gca = GlobalControlAgent(CASE, db, db_path=tmp_path / "db.json")    # its own swarm: 20 x 10, stall 4
    s = scn(8, 9, 150, "k")
    env = mas_env(CASE, scenarios=(s,))
    pol = MASPolicy(env, db, classifiers, gca=gca)
    first = run_episode(env, pol, s.id)
    assert all(first["reports"][a]["unknown"] for a in GENS)
    assert first["learned"]["designed"] == list(GENS) and "designed" in first["learned"]["action"]
    assert set(ControllerDB.load(tmp_path / "db.json").entries["8-9/0"]["gens"]) == set(GENS)
    named = [a for a in GENS if first["reports"][a]["line"] == [8, 9]]
    assert named                                           # the classifiers recognise the fault
    second = run_episode(env, pol, s.id)
    assert all(second["reports"][a]["found"] == ((8, 9), 0) for a in named)
    assert all(second["j_lca"][a] < first["j_lca"][a] for a in named)


def test_the_global_agent_retrains_the_classifiers_that_missed_a_disturbance(tmp_path):
    """A 4-5 fault through 0.01 pu (twice the trained resistance range): the agents whose
    network did not name 4-5 are retrained on the grid plus windows of that disturbance."""
    from dgenv.agents_reference import ClassifierTrainer

    table = {g: load_shipped(CASE, g, "modern") for g in GENS}
    s = Scenario(f"{CASE}/test-agents/r01", CASE, (fault(4, 5, 0.1, 0.18, "keep", r=0.01),))
    env = mas_env(CASE, scenarios=(s,))
    trainer = ClassifierTrainer(CASE, table, models_dir=tmp_path, epochs=2)
    pol = MASPolicy(env, shipped_database(CASE), table, trainer=trainer)
    old = dict(table)
    r = run_episode(env, pol, s.id)
    missed = [a for a in GENS if r["reports"][a]["line"] != [4, 5]]
    assert missed and r["retrained"]["retrained"] == missed          # the fault fools at least one
    rec = r["retrained"]
    assert rec["new_windows"] == 24 and not rec["new_class"]
    for a in GENS:
        assert (table[a] is not old[a]) == (a in missed)                 # only the ones that missed
    base_rows = old[missed[0]].training_record["n_train_rows"]
    assert table[missed[0]].training_record["n_train_rows"] == base_rows + 240    # 24 windows x 10
    assert (tmp_path / f"classifier_{CASE}_{missed[0]}_modern.pt").is_file()
    assert all(0.0 <= rec["agents"][a]["accuracy_after"] <= 1.0 for a in missed)


def test_the_global_agent_owns_the_classifier_trainer():
    """``MASPolicy(trainer=...)`` hands the trainer to the global agent (building one that only
    retrains when none is given); a global agent with another trainer is refused."""
    from dgenv.agents_reference import ClassifierTrainer

    s = scn(4, 5, 120, "o")
    env = mas_env(CASE, scenarios=(s,))
    db = ControllerDB(CASE)
    table = {}
    trainer = ClassifierTrainer(CASE, table)
    pol = MASPolicy(env, db, table, trainer=trainer)
    assert pol.trainer is trainer and pol.gca.trainer is trainer and not pol.gca.designs and pol.gca.db is db
    gca = GlobalControlAgent(CASE, db)
    pol = MASPolicy(env, db, table, gca=gca, trainer=trainer)
    assert pol.gca is gca and gca.trainer is trainer and gca.designs
    with pytest.raises(ValueError, match="trainer"):
        MASPolicy(env, db, table, gca=gca, trainer=ClassifierTrainer(CASE, table))
    assert MASPolicy(env, db, table).trainer is None and MASPolicy(env, db, table).gca is None
    quiet = Scenario(f"{CASE}/test-agents/none", CASE, ())
    done = GlobalControlAgent(CASE, db, trainer=trainer, designs=False).end_episode(quiet, {}, {})
    assert done["learned"] is None and done["retrained"]["retrained"] == []


def test_the_global_agent_restores_disconnected_microturbines():
    """Disconnected by a hair-trigger protection, the MTs run on in speed mode; the global agent
    requests restoration, and the synchro-check closes their breakers about a minute later."""
    s = scn(6, 7, 150, "restore")
    env = mas_env(CASE, scenarios=(s,), allow_reconnect=True, reconnect_delay=0.5, horizon=90.0)
    pol = MASPolicy(env, shipped_database(CASE), {g: load_shipped(CASE, g) for g in GENS},
                    config=LCAConfig(w_persist=0.002, t_persist=0.2))
    obs, infos = env.reset(options={"scenario": s.id})
    pol.reset(s)
    seen = {a: [] for a in GENS}
    while env.agents:
        obs, _, _, _, infos = env.step(pol(obs, infos))
        for a in infos:
            seen[a].append((float(infos[a]["t"]), infos[a]["connected"]))
    tripped = [a for a in GENS if not all(c for _, c in seen[a])]
    assert tripped and all(infos[a]["verdict"] == "stable" for a in GENS)
    for a in tripped:
        back = [t for (t, c), (_, c0) in zip(seen[a][1:], seen[a]) if c and not c0]
        assert back and back[0] > 20.0                                     # not before the speed came down
        assert any("restoration requested" in m for _, m in pol.lcas[a].log)
    with pytest.raises(ValueError, match="restore_delay"):
        MASPolicy(env, shipped_database(CASE), {}, restore_delay=-1.0)
