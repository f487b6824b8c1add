"""The command line: simulate writes the documented CSV; bad arguments give clear errors."""

import csv
import json

import pytest

from dgenv.cli import main


def test_simulate_writes_csv_and_plot(tmp_path, capsys):
    out, png = tmp_path / "f.csv", tmp_path / "f.png"
    rc = main(["simulate", "ieee37_3mt", "--fault", "line=8-9", "--t-fault", "0.2", "--t-clear", "0.3",
               "--clear-mode", "keep", "--t-end", "0.6", "--dt", "0.002", "--out", str(out),
               "--plot", str(png)])
    assert rc == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[0] == "t"
    for gid in ("MT1", "MT2", "MT3"):
        for q in ("delta_deg", "omega_pu", "vt_pu", "pe_pu", "qe_pu"):
            assert f"{gid}.{q}" in header
    assert "bus8.v_pu" in header and "bus799.v_pu" in header
    assert len(rows) == 1 + 301
    v8 = [float(r[header.index("bus8.v_pu")]) for r in rows[1:]]
    assert min(v8) == 0.0 and v8[0] > 0.9          # bolted fault at the 8 end of line 8-9
    assert png.stat().st_size > 10_000


def test_load_scale_changes_operating_point(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    base = ["simulate", "ieee37_3mt", "--fault", "line=4-5", "--t-fault", "0.1", "--t-clear", "0.2",
            "--t-end", "0.3"]
    assert main(base + ["--out", str(a)]) == 0
    assert main(base + ["--out", str(b), "--load-scale", "1.2"]) == 0
    va = next(csv.DictReader(open(a)))["bus30.v_pu"]
    vb = next(csv.DictReader(open(b)))["bus30.v_pu"]
    assert float(vb) < float(va)


@pytest.mark.parametrize("args, message", [
    (["--fault", "line=4-99"], "bus 99"),
    (["--fault", "line=4-9"], "no in-service line"),
    (["--fault", "bus=7", "--clear-mode", "trip"], "needs a line fault"),
    (["--fault", "line=4-5", "--t-clear", "0.05"], "t-clear"),
])
def test_simulate_bad_arguments(tmp_path, capsys, args, message):
    base = {"--t-fault": "0.1", "--t-clear": "0.2", "--t-end": "0.5", "--out": str(tmp_path / "x.csv")}
    for k in range(0, len(args), 2):
        base[args[k]] = args[k + 1]
    argv = ["simulate", "ieee37_3mt"] + [x for kv in base.items() for x in kv]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


def test_case_show_and_export(tmp_path, capsys):
    assert main(["case", "show", "ieee37_3mt"]) == 0
    assert "power flow converged" in capsys.readouterr().out
    out = tmp_path / "a.json"
    assert main(["case", "export", "wscc9", "--to", "andes", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert {"Bus", "Line", "GENROU", "EXST1"} <= set(data)
    assert main(["case", "show", "nosuch"]) == 2


@pytest.mark.parametrize("extra, message", [
    (["--code", "7"], "must be one of 0-5"),
    (["--code", "5"], "needs --fault bus=N"),
])
def test_simulate_bad_codes(tmp_path, capsys, extra, message):
    argv = ["simulate", "ieee37_3mt", "--fault", "line=8-9", "--t-fault", "0.1", "--t-clear", "0.2",
            "--t-end", "0.3", "--out", str(tmp_path / "x.csv")] + extra
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_simulate_unbalanced_fault_and_load_loss(tmp_path):
    out = tmp_path / "lg.csv"
    assert main(["simulate", "ieee37_3mt", "--fault", "line=8-9", "--code", "1", "--t-fault", "0.1",
                 "--t-clear", "0.2", "--clear-mode", "keep", "--t-end", "0.3", "--out", str(out)]) == 0
    v8 = [float(r["bus8.v_pu"]) for r in csv.DictReader(open(out))]
    assert 0.3 < min(v8) < 0.95                              # an LG fault: depressed, not zero
    out = tmp_path / "ll.csv"
    assert main(["simulate", "ieee37_3mt", "--fault", "bus=2", "--code", "5", "--t-fault", "0.1",
                 "--t-clear", "0.2", "--clear-mode", "keep", "--t-end", "0.3", "--out", str(out)]) == 0
