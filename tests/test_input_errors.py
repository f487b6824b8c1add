"""Bad inputs give one-line messages (CLI: exit 2, no traceback, nothing written) or a
``ValueError`` naming the field, never a silent wrong result."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "train" / "shipped"


def run_cli(*args, cwd=None):
    """``python -m dgenv ARGS``: ``(returncode, stdout, stderr)``."""
    p = subprocess.run([sys.executable, "-m", "dgenv", *map(str, args)], capture_output=True, text=True,
                       cwd=cwd or ROOT, timeout=120)
    return p.returncode, p.stdout, p.stderr


def assert_one_line_error(rc, err, *needles):
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("dgenv: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def _copy_policy(src: str, dst: Path, **changes) -> Path:
    """A copy of a shipped policy's ``model.zip`` and ``policy.json`` with fields of the sidecar
    replaced (``env_options`` merged); returns the model path."""
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy(SHIPPED / src / "model.zip", dst / "model.zip")
    meta = json.loads((SHIPPED / src / "policy.json").read_text())
    opts = changes.pop("env_options", {})
    meta.update(changes)
    meta["env_options"] = {**meta["env_options"], **opts}
    (dst / "policy.json").write_text(json.dumps(meta))
    return dst / "model.zip"


# ---------------------------------------------------------------- 1. a learned policy's task
def test_benchmark_refuses_a_policy_of_another_task(tmp_path):
    out = tmp_path / "bench"
    rc, _, err = run_cli("benchmark", "ieee37_3mt_v0", "--policies", "ppo:train/shipped/ppo_aens_v0/model.zip",
                         "--out", out, "--n", "1", "--quiet")
    assert_one_line_error(rc, err, "'env'", "aens_v0", "ieee37_3mt_v0")
    assert not out.exists()


def test_load_learned_checks_env_and_version(tmp_path):
    from dgenv.policies.learned.sb3 import load as load_learned

    model = SHIPPED / "ppo_ieee37_3mt_v0" / "model.zip"
    assert load_learned(model, env_name="ieee37_3mt").env_options == {}      # the case names its v0 task
    with pytest.raises(ValueError, match=r"'env' is 'ieee37_3mt_v0'.*asks for ieee37_3mt_v1"):
        load_learned(model, env_name="ieee37_3mt_v1")
    odd = _copy_policy("ppo_ieee37_3mt_v0", tmp_path / "odd", case="aens")
    with pytest.raises(ValueError, match=r"'case' is 'aens'.*'ieee37_3mt'"):
        load_learned(odd, env_name="ieee37_3mt_v0")


def test_benchmark_refuses_recorded_options_that_differ(tmp_path):
    from dgenv.policy_benchmark import run_benchmark

    model = _copy_policy("ppo_ieee37_3mt_v0", tmp_path / "w7", env_options={"obs_window": 7})
    with pytest.raises(ValueError, match=r"env_options\['obs_window'\] is 7 \(recorded\).*has 5"):
        run_benchmark("ieee37_3mt_v0", f"ppo:{model}", "test", tmp_path / "out", n=1, progress=False)
    assert not (tmp_path / "out").exists()
    mode = _copy_policy("ppo_ieee37_3mt_v0", tmp_path / "mode", env_options={"action_mode": "continuous"})
    with pytest.raises(ValueError, match=r"env_options\['action_mode'\] is 'continuous'.*'discrete'"):
        run_benchmark("ieee37_3mt_v0", f"ppo:{mode}", "test", None, n=1, progress=False)


def test_a_model_without_sidecar_is_flagged_not_checked(tmp_path):
    from dgenv.policies.learned import NO_SIDECAR_NOTE
    from dgenv.policies.learned.sb3 import load as load_learned

    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copy(SHIPPED / "ppo_aens_v0" / "model.zip", bare / "model.zip")
    pol = load_learned(bare / "model.zip", env_name="ieee37_3mt_v0")
    assert pol.recorded_options is None and pol.note == NO_SIDECAR_NOTE
    assert load_learned(SHIPPED / "ppo_aens_v0" / "model.zip", env_name="aens_v0").note is None


def test_a_truncated_model_zip_is_a_value_error(tmp_path):
    from dgenv.policies.learned.sb3 import load as load_learned

    data = (SHIPPED / "ppo_ieee37_3mt_v0" / "model.zip").read_bytes()
    cut = tmp_path / "model.zip"
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(ValueError, match=r"is not a readable PPO model"):
        load_learned(cut)


def test_benchmark_out_an_existing_file(tmp_path):
    f = tmp_path / "taken.txt"
    f.write_text("keep me\n")
    rc, _, err = run_cli("benchmark", "ieee37_3mt_v0", "--policies", "fixed-pss", "--out", f, "--n", "1", "--quiet")
    assert_one_line_error(rc, err, "out:", str(f))
    assert f.read_text() == "keep me\n"


# ---------------------------------------------------------------- 2. controller databases
DATA = ROOT / "dgenv" / "data"


def _tampered_db(tmp_path, text_change=None, **entry_change):
    """A copy of the shipped ieee37_3mt database, with MT1's KS of its first entry set through
    ``entry_change`` (``KS=...``) or the file's text edited by ``text_change(text)``."""
    d = json.loads((DATA / "controller_db_ieee37_3mt.json").read_text())
    first = next(iter(d["entries"].values()))
    first["gens"]["MT1"].update(entry_change)
    text = json.dumps(d)
    if text_change is not None:
        text = text_change(text)
    path = tmp_path / "db.json"
    path.write_text(text)
    return path


def test_the_shipped_databases_load_for_their_case():
    from dgenv.agents_reference.mas import SHIPPED_DB
    from dgenv.baselines.controller_db import ControllerDB

    for case, name in SHIPPED_DB.items():
        db = ControllerDB.load(DATA / name, case=case)
        assert db.case == case and len(db) > 0


@pytest.mark.parametrize("value, match", [("NaN", r"NaN is not a number JSON allows"),
                                          ("-1e6", r"KS = -1000000.0 is outside its design bounds"),
                                          ("1e400", r"Infinity|not a finite number")])
def test_a_database_with_a_bad_gain_is_refused(tmp_path, value, match):
    from dgenv.baselines.controller_db import ControllerDB

    path = _tampered_db(tmp_path, lambda t: t.replace('"KS": 12345.5', f'"KS": {value}'), KS=12345.5)
    with pytest.raises(ValueError, match=match):
        ControllerDB.load(path)


def test_database_show_refuses_nan_and_another_case(tmp_path):
    path = _tampered_db(tmp_path, lambda t: t.replace('"KS": 12345.5', '"KS": NaN'), KS=12345.5)
    rc, out, err = run_cli("database", "show", path)
    assert_one_line_error(rc, err, "NaN")
    assert out == ""
    good = tmp_path / "good.json"
    shutil.copy(DATA / "controller_db_ieee37_3mt.json", good)
    rc, _, err = run_cli("database", "show", good, "--case", "aens")
    assert_one_line_error(rc, err, "'ieee37_3mt'", "'aens'")
    rc, out, _ = run_cli("database", "show", good, "--case", "ieee37_3mt")
    assert rc == 0 and "case ieee37_3mt, 39 classes" in out


def test_a_database_relabelled_for_another_case_is_refused(tmp_path):
    from dgenv.agents_reference import shipped_database
    from dgenv.baselines.controller_db import ControllerDB

    path = _tampered_db(tmp_path, lambda t: t.replace('"case": "ieee37_3mt"', '"case": "aens"'))
    with pytest.raises(ValueError, match=r"field 'case' is 'aens', expected a database of case 'ieee37_3mt'"):
        ControllerDB.load(path, case="ieee37_3mt")
    assert ControllerDB.load(path).case == "aens"           # no expectation given: loads as labelled
    assert shipped_database("aens").case == "aens"


def test_a_database_with_an_unknown_dg_or_field_is_refused(tmp_path):
    from dgenv.baselines.controller_db import ControllerDB

    d = json.loads((DATA / "controller_db_ieee37_3mt.json").read_text())
    first = next(iter(d["entries"].values()))
    first["gens"]["MT9"] = first["gens"].pop("MT1")
    path = tmp_path / "db9.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"gens\['MT9'\]: DG 'MT9' is not one of the database's DGs \['MT1'"):
        ControllerDB.load(path)
    path = _tampered_db(tmp_path, KSS=1.0)
    with pytest.raises(ValueError, match=r"\.KSS: unknown field"):
        ControllerDB.load(path)


def test_a_missing_database_file_is_one_line(tmp_path):
    rc, _, err = run_cli("database", "show", tmp_path / "nope.json")
    assert_one_line_error(rc, err, "nope.json", "does not exist")


# ---------------------------------------------------------------- 3. play
def test_play_refuses_a_suffix_other_than_gif(tmp_path):
    rc, out, err = run_cli("play", "ieee37_3mt_v0", "--out", tmp_path / "p.png")
    assert_one_line_error(rc, err, "p.png", ".gif", ".png")
    assert out == "" and list(tmp_path.iterdir()) == []


def test_play_creates_folders_and_reports_the_final_verdict(tmp_path):
    gif = tmp_path / "a" / "b" / "episode.gif"
    rc, out, err = run_cli("play", "ieee37_3mt_v0", "--policy", "random", "--seed", "0", "--every", "50",
                           "--out", gif)
    assert rc == 0, err
    assert gif.read_bytes()[:4] == b"GIF8"
    assert "13 steps, all DGs disconnected;" in out          # the episode ended early: not "running"
    assert [p.name for p in gif.parent.iterdir()] == ["episode.gif"]


# ---------------------------------------------------------------- 4. messages instead of tracebacks
def test_a_missing_design_file_is_one_line(tmp_path):
    out = tmp_path / "s.csv"
    rc, _, err = run_cli("simulate", "ieee37_3mt", "--fault", "line=1-2", "--t-fault", "0.1", "--t-clear", "0.2",
                         "--t-end", "0.3", "--out", out, "--design", tmp_path / "nope.json")
    assert_one_line_error(rc, err, "--design", "nope.json", "does not exist")
    assert not out.exists()
    from dgenv.baselines.gpso import load_design

    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"not a dgenv design file \(it holds a JSON list\)"):
        load_design(tmp_path / "list.json")


def _tiny_dataset(tmp_path, n_samples: int):
    import numpy as np

    from dgenv.baselines.classifier_data import Dataset

    n = 4
    ds = Dataset(np.full((n, 1, n_samples), 0.9, dtype=np.float32), np.zeros(n, dtype=np.int64),
                 np.zeros(n, dtype=np.int64), np.ones(n), np.full(n, 0.1), np.zeros(n), np.array([[1, 2]]), ("MT1",),
                 {})
    return ds.save(tmp_path / "held_out")


def test_a_truncated_dataset_is_a_value_error(tmp_path):
    from dgenv.baselines.classifier_data import load_dataset

    npz = _tiny_dataset(tmp_path, 10)
    assert load_dataset(npz).n == 4
    data = npz.read_bytes()
    npz.write_bytes(data[:len(data) // 2])
    with pytest.raises(ValueError, match=r"is not a readable npz of plain arrays"):
        load_dataset(npz)


def test_classifier_eval_with_swapped_arguments(tmp_path):
    from dgenv.baselines.classifier import shipped_path

    model = shipped_path("ieee37_3mt", "MT1")
    npz = _tiny_dataset(tmp_path, 10)
    rc, out, err = run_cli("classifier", "eval", npz, model)
    assert_one_line_error(rc, err, "MODEL", "DATA", "swapped")
    assert out == ""
    rc, _, err = run_cli("classifier", "eval", tmp_path / "missing.pt", npz)
    assert_one_line_error(rc, err, "MODEL:", "missing.pt does not exist")


def test_reproduce_out_an_existing_file(tmp_path):
    f = tmp_path / "taken"
    f.write_text("keep me\n")
    rc, out, err = run_cli("reproduce", "section-4.3", "--out", f)
    assert_one_line_error(rc, err, "out:", "existing file")
    assert f.read_text() == "keep me\n" and sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


# ---------------------------------------------------------------- 5. staged output, file modes
def test_a_staged_study_moves_its_folder_into_place_only_when_done(tmp_path):
    from dgenv.reproduce import staged

    def study(out_dir, fail=False):
        Path(out_dir, "report.md").write_text("# done\n")
        if fail:
            raise KeyboardInterrupt
        return {"files": [str(Path(out_dir) / "report.md")]}

    out = tmp_path / "deep" / "out"
    with pytest.raises(KeyboardInterrupt):
        staged(study)(out, fail=True)
    assert list((tmp_path / "deep").iterdir()) == []            # no half-written folder, no temporary one
    res = staged(study)(out)
    assert (out / "report.md").read_text() == "# done\n"
    assert res["files"] == [str(out / "report.md")]
    assert sorted(p.name for p in (tmp_path / "deep").iterdir()) == ["out"]
    (out / "other.txt").write_text("kept\n")
    staged(study)(out)                                          # into an existing folder: files replaced, others kept
    assert sorted(p.name for p in out.iterdir()) == ["other.txt", "report.md"]


def test_atomic_writes_get_the_mode_of_a_plain_open(tmp_path):
    import os
    import stat

    from dgenv.atomic import write_text_atomic
    from dgenv.envs.play import play

    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "new.txt", "x")
        assert stat.S_IMODE(os.stat(tmp_path / "new.txt").st_mode) == 0o644
        secret = tmp_path / "secret.txt"
        secret.write_text("a")
        os.chmod(secret, 0o600)
        write_text_atomic(secret, "b")                           # an existing file keeps its mode, as with open()
        assert stat.S_IMODE(os.stat(secret).st_mode) == 0o600 and secret.read_text() == "b"
        gif = tmp_path / "e.gif"
        play("ieee37_3mt_v0", policy="random", seed=0, every=50, out=str(gif))
        assert stat.S_IMODE(os.stat(gif).st_mode) == 0o644      # was 0600 (mkstemp)
    finally:
        os.umask(old)


def test_a_database_entry_of_the_wrong_type_is_refused(tmp_path):
    from dgenv.baselines.controller_db import ControllerDB

    d = json.loads((DATA / "controller_db_aens.json").read_text())
    key = next(iter(d["entries"]))
    d["entries"][key] = "1-2/0"
    path = tmp_path / "db.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=rf"entries\['{key}'\] must be an object, got str"):
        ControllerDB.load(path, case="aens")


def test_an_output_below_a_file_is_refused_before_the_run(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    rc, _, err = run_cli("play", "ieee37_3mt_v0", "--out", f / "e.gif")
    assert_one_line_error(rc, err, "out:", "is a file, not a folder")
    rc, _, err = run_cli("benchmark", "ieee37_3mt_v0", "--policies", "fixed-pss", "--out", f / "bench", "--quiet")
    assert_one_line_error(rc, err, "out:", "is a file, not a folder")
    (tmp_path / "d.gif").mkdir()
    rc, _, err = run_cli("play", "ieee37_3mt_v0", "--out", tmp_path / "d.gif")
    assert_one_line_error(rc, err, "d.gif is a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.gif", "file"] and f.read_text() == "x"
    assert list((tmp_path / "d.gif").iterdir()) == []
