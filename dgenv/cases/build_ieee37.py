"""Build the IEEE-37 feeder cases ``ieee37_3mt.json`` and ``ieee37_2mt.json``.

Source: the balanced single-phase equivalent of the IEEE 37-node feeder printed in
Appendix B (Table B.1) of the dissertation, transcribed in ``data/ieee37_appendix_b.csv``,
with the microturbine synchronous generators of Table C.3, the prime mover of Table C.1 and
the load-following PI gains of Table 4.2.  Every assumption is written into the case's
``notes`` and explained in ``docs/cases.md``.

Run either way (stdlib only, deterministic output)::

    python -m dgenv.cases.build_ieee37                 # bus 21 load 14 kW + j7 kVAr (default)
    python dgenv/cases/build_ieee37.py --bus21-kvar 70 # the value as printed in Table B.1

With a bus-21 reactive load other than the default the files get a suffix
(``ieee37_3mt_bus21q70.json``) so the shipped cases are never overwritten by accident.
"""

import argparse
import csv
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
DATA_DIR = HERE / "data"
CSV_PATH = DATA_DIR / "ieee37_appendix_b.csv"

# --------------------------------------------------------------------------- bases
S_BASE = 1.0                       # MVA, system base of the feeder cases
FREQ = 60.0                        # Hz
V_FEEDER = 4.8                     # kV line-to-line, buses 1..37
Z_BASE = V_FEEDER ** 2 / S_BASE    # 23.04 ohm
DEFAULT_BUS21_KVAR = 7.0           # Table B.1 prints 70; 7 fits the kVAr = kW/2 pattern

# ------------------------------------------------------------- substation (Slack 799)
SUB_BUS = 799
SUB_VN = 230.0                     # kV, IEEE-37 substation transformer 230/4.8 kV
SUB_XFMR_MVA = 2.5                 # 2500 kVA, R = 2 %, X = 8 % on its own rating
SUB_XFMR_R = 0.02 * S_BASE / SUB_XFMR_MVA    # 0.008 pu on 1 MVA
SUB_XFMR_X = 0.08 * S_BASE / SUB_XFMR_MVA    # 0.032 pu on 1 MVA

# ------------------------------------------------------------ microturbine generators
MT_VN = 0.38                       # kV, Table C.3
MT_BUS_OFFSET = 100                # MT terminal bus idx = 100 + feeder bus
MT_XFMR_R = 0.005                  # pu on the machine rating (assumed, typical)
MT_XFMR_X = 0.05                   # pu on the machine rating (assumed, typical)

# Table C.3, reactances printed "in pu" but clearly in percent (Xd "345 pu" = 3.45 pu);
# ra is read the same way (0.095 -> 0.00095 pu).  GENROU has one X'' (xd2 = xq2 = X''d).
MACHINES = {
    1: dict(Sn=0.2, ra=0.095 / 100, xd=345 / 100, xq=207 / 100, xd1=24 / 100, xq1=22 / 100,
            xd2=16.5 / 100, Td10=1.725, Td20=0.015, Tq10=1.700, H=1.5),
    # X'q is not printed for machine #2: machine #1's ratio X'q/X'd = 22/24 applied to
    # X'd = 0.22 gives 0.2017, rounded to 0.20.
    2: dict(Sn=0.3, ra=0.067 / 100, xd=260 / 100, xq=156 / 100, xd1=22 / 100, xq1=0.20,
            xd2=15.0 / 100, Td10=1.182, Td20=0.015, Tq10=1.180, H=1.8),
}
XL = 0.10                          # assumed leakage reactance (< xd2), not in Table C.3
TQ20 = 0.015                       # assumed: the printed "T''qo" is a transient value

SEXS = dict(TATB=1.0, TB=1.0, K=50.0, TE=0.02, EMIN=-4.0, EMAX=6.0)
# Untuned default PSS. Small-signal analysis of ieee37_3mt: without PSS the ~3.5 Hz local
# modes have a damping ratio of about 0.13; KS = 1 with these lead-lags raises it to about
# 0.21, while KS = 10 destabilises an exciter-PSS mode near 8 Hz (dgenv eigenvalue sweep).
IEEEST = dict(MODE=1, A1=0.0, A2=0.0, A3=0.0, A4=0.0, A5=0.0, A6=0.0,
              T1=0.2, T2=0.05, T3=0.2, T4=0.05, T5=5.0, T6=5.0,
              KS=1.0, LSMAX=0.1, LSMIN=-0.1, VCU=999.0, VCL=-999.0)
# Table C.1, Fig. 3.2: f2 = 1.3 (Wf - 0.23) + 0.5 (1 - N)
ROWEN = dict(K6=0.23, a=1.0, b=0.05, c=1.0, TF=0.4, KF=0.0, ECR=0.01, TCD=0.2,
             af2=-1.3 * 0.23, bf2=1.3, cf2=0.5)
LFPI_LIMITS = dict(umin=0.001, umax=1.0)
# Table 4.2 (designed for MT1/MT2/MT3 at buses 6/12/15)
LFPI_GAINS = {"MT1": (0.0096, 0.2241), "MT2": (0.3552, 0.2656), "MT3": (0.8115, 0.8577)}

# label, feeder bus, machine (Table C.3 column), turbine rating Tn (MW), dispatch p0 (MW),
# Table 4.2 column used for the LFPI gains
CONFIGS = {
    "ieee37_3mt": dict(
        title="IEEE 37-node feeder (balanced equivalent) with three 160 kW microturbines "
              "at buses 6, 12, 15",
        mts=[("MT1", 6, 1, 0.16, 0.1246, "MT1"),
             ("MT2", 12, 1, 0.16, 0.1246, "MT2"),
             ("MT3", 15, 1, 0.16, 0.1246, "MT3")],
        notes=[
            "Configuration of dissertation sections 4.2, 4.4.2, 4.5: three 160 kW MTs at "
            "buses 6, 12, 15, each dispatched at 124.6 kW (Table 4.4: 373.8 kW = 46 % of "
            "the 814 kW load); the substation supplies the rest.",
            "Each MT is a 200 kVA machine #1 of Table C.3 (rated 200 kW) driven by a 160 kW "
            "turbine (Tn = 0.16 MW).",
            "LFPI gains are Table 4.2 MT1/MT2/MT3 in bus order 6, 12, 15; kw = 1000 ki.",
        ]),
    "ieee37_3mt_ends": dict(
        title="IEEE 37-node feeder (balanced equivalent) with three 160 kW microturbines "
              "at the lateral ends, buses 26, 31, 35",
        mts=[("MT1", 26, 1, 0.16, 0.1246, "MT1"),
             ("MT2", 31, 1, 0.16, 0.1246, "MT2"),
             ("MT3", 35, 1, 0.16, 0.1246, "MT3")],
        notes=[
            "The ieee37_3mt machines, turbines, controllers and dispatch (124.6 kW each) moved "
            "from buses 6, 12, 15 to the ends of three laterals, buses 26, 31 and 35: each MT "
            "then feeds the substation through a long chain of lines (not a configuration of "
            "the dissertation; a placement variant of its sections 4.2 and 4.4.2).",
            "LFPI gains are Table 4.2 MT1/MT2/MT3 in bus order 26, 31, 35 (designed for "
            "buses 6, 12, 15, not redesigned); kw = 1000 ki.",
        ]),
    "ieee37_2mt": dict(
        title="IEEE 37-node feeder (balanced equivalent) with a 160 kW microturbine at bus 13 "
              "and a 240 kW microturbine at bus 36",
        mts=[("MT1", 13, 1, 0.16, 0.152, "MT1"),
             ("MT2", 36, 2, 0.24, 0.228, "MT2")],
        notes=[
            "Configuration of dissertation section 4.4.1: MT 160 kW at bus 13 (machine #1 of "
            "Table C.3, 200 kVA) and MT 240 kW at bus 36 (machine #2, 300 kVA).",
            "Dispatch 95 % of the turbine rating (152 kW and 228 kW, 380 kW = 46.7 % of the "
            "814 kW load). The dissertation's 'about 49 %' is 400 kW, i.e. 100 % of Tn, but "
            "there the load-following PI output sits at its 1.0 pu upper limit and has no "
            "headroom; 95 % keeps it inside its range.",
            "The dissertation gives no load-following gains for this configuration; Table 4.2 "
            "MT1 gains are used for MT1 (bus 13) and MT2 gains for MT2 (bus 36); kw = 1000 ki.",
        ]),
    "ieee37_mt_sofc": dict(
        title="IEEE 37-node feeder (balanced equivalent) with a 240 kW microturbine at bus 11 "
              "and a 100 kW solid oxide fuel cell at bus 13",
        mts=[("MT1", 11, 2, 0.24, 0.228, "MT1")],
        sofcs=[("FC1", 13, 0.1, 0.1)],
        notes=[
            "Configuration of dissertation section 4.3: MT 240 kW at bus 11 (machine #2 of "
            "Table C.3, 300 kVA) and a 100 kW SOFC at bus 13; DGs supply about 42 % of the load.",
            "MT dispatch 95 % of its turbine rating (228 kW, for the PI headroom, as ieee37_2mt), "
            "SOFC at its 100 kW rating: 328 kW = 40 % of the 814 kW load.",
            "SOFC: Padulles / Zhu-Tomsovic 100 kW stack parameters (dgenv/sim/models/sofc.py), "
            "inverter behind a 10 % coupling reactance on its 100 kVA rating, feeding bus 13 "
            "through a 0.38/4.8 kV transformer like the MTs; PI power and voltage controls with "
            "the model's default gains (placeholders, to be tuned as in section 4.3.2).",
            "LFPI gains: Table 4.2 MT1 column; kw = 1000 ki.",
        ]),
}

COMMON_NOTES = [
    "Network: Table B.1 of the dissertation (balanced single-phase equivalent of the IEEE "
    "37-node feeder), 36 radial branches, R and X in ohm per phase converted with "
    "Zbase = 4.8^2 / 1.0 = 23.04 ohm; no line charging (none is given).",
    "Loads from Table B.1 in kW / kVAr on the 1 MVA base; zero loads are omitted. Total "
    "814 kW (Table 4.4; the text also says 819 kW).",
    "Bus 21 is printed 14 kW / 70 kVAr; every other load has kVAr = kW / 2 (to the kVAr), "
    "so {bus21} kVAr is used here. Rebuild with "
    "`python -m dgenv.cases.build_ieee37 --bus21-kvar 70` for the printed value.",
    "Substation: Slack bus 799 (230 kV, v0 1.0, a0 0), an infinite bus in the time domain, "
    "behind the IEEE-37 substation transformer 799-1 (2500 kVA, 230/4.8 kV, R 2 %, X 8 % "
    "-> r 0.008, x 0.032 pu on 1 MVA), nominal tap.",
    "Each MT connects through its own step-up transformer 0.38/4.8 kV (not given in the "
    "source; assumed r 0.5 %, x 5 % on the machine rating) from bus 100+N to feeder bus N.",
    "GENROU from Table C.3 with its reactances read in percent (Xd '345 pu' = 3.45 pu) and "
    "ra read the same way (0.095 -> 0.00095 pu, 0.067 -> 0.00067 pu).",
    "GENROU has a single subtransient reactance: xd2 = xq2 = X''d (the printed X''q, 24.75 / "
    "22.5, exceeds X'q and cannot be used).",
    "Tq10 = the printed T''qo (1.7 s / 1.18 s), which is a transient value; Tq20 = 0.015 s "
    "(assumed, equal to T''do); xl = 0.1 pu (assumed, below xd2).",
    "Machine #2 has no X'q in Table C.3: xq1 = 0.20 pu (machine #1's X'q/X'd ratio).",
    "M = 2H (H 1.5 s / 1.8 s on the machine rating), D = 0, no saturation.",
    "Exciter SEXS (fast static, assumed typical values), PSS IEEEST speed input (MODE 1, "
    "placeholder lead-lag settings, to be tuned), prime mover ROWEN (Table C.1, "
    "f2 = 1.3 (Wf - 0.23) + 0.5 (1 - N)) with the load-following PI LFPI of Fig. 4.1 "
    "(output 0.001..1 pu).",
    "Loads are constant impedance in the time domain (p2z = q2z = 1).",
]


def num(x):
    """Round to 10 significant digits so the JSON is short and reproducible."""
    return float(f"{x:.10g}")


def read_csv(path):
    branches, loads = [], {}
    with open(path, newline="") as f:
        for row in csv.reader(f):
            if not row or row[0].startswith("#"):
                continue
            if row[0] == "branch":
                branches.append((int(row[1]), int(row[2]), float(row[3]), float(row[4])))
            elif row[0] == "load":
                loads[int(row[1])] = (float(row[2]), float(row[3]))
            else:
                raise ValueError(f"{path}: unknown row kind {row[0]!r}")
    return branches, loads


def build_case(name, cfg, branches, loads, bus21_kvar):
    loads = dict(loads)
    p21, _ = loads[21]
    loads[21] = (p21, bus21_kvar)
    feeder_buses = sorted({b for br in branches for b in br[:2]})
    assert feeder_buses == list(range(1, 38)), "Table B.1 must give buses 1..37"

    buses = [dict(idx=SUB_BUS, name="SUB", Vn=SUB_VN, v0=1.0, a0=0.0)]
    buses += [dict(idx=b, name=f"N{b}", Vn=V_FEEDER, v0=1.0, a0=0.0) for b in feeder_buses]

    lines = [dict(idx=f"T{SUB_BUS}-1", name="substation transformer", bus1=SUB_BUS, bus2=1,
                  r=num(SUB_XFMR_R), x=num(SUB_XFMR_X), b=0.0, tap=1.0, trans=1)]
    for f, t, r_ohm, x_ohm in branches:
        lines.append(dict(idx=f"L{f}-{t}", bus1=f, bus2=t, r=num(r_ohm / Z_BASE),
                          x=num(x_ohm / Z_BASE), b=0.0, trans=0))

    pq = [dict(idx=f"PQ{b}", bus=b, p0=num(p / 1000 / S_BASE), q0=num(q / 1000 / S_BASE))
          for b, (p, q) in sorted(loads.items()) if p != 0 or q != 0]
    slack = [dict(idx="SUB", bus=SUB_BUS, v0=1.0, a0=0.0)]

    pv, genrou, sexs, pss, rowen, lfpi = [], [], [], [], [], []
    for label, bus, mach, tn, p0, gains_col in cfg["mts"]:
        m = MACHINES[mach]
        mt_bus = MT_BUS_OFFSET + bus
        buses.append(dict(idx=mt_bus, name=f"{label}_LV", Vn=MT_VN, v0=1.0, a0=0.0))
        lines.append(dict(idx=f"T{mt_bus}-{bus}", name=f"{label} step-up transformer",
                          bus1=mt_bus, bus2=bus, r=num(MT_XFMR_R * S_BASE / m["Sn"]),
                          x=num(MT_XFMR_X * S_BASE / m["Sn"]), b=0.0, tap=1.0, trans=1))
        pv.append(dict(idx=f"PV_{label}", bus=mt_bus, p0=num(p0 / S_BASE), v0=1.0))
        genrou.append(dict(
            idx=label, name=f"{label} (Table C.3 machine #{mach})", bus=mt_bus,
            gen=f"PV_{label}", Sn=m["Sn"], Vn=MT_VN, fn=FREQ, M=num(2 * m["H"]), D=0.0,
            ra=num(m["ra"]), xl=XL, xd=num(m["xd"]), xq=num(m["xq"]), xd1=num(m["xd1"]),
            xq1=num(m["xq1"]), xd2=num(m["xd2"]), xq2=num(m["xd2"]),
            Td10=m["Td10"], Tq10=m["Tq10"], Td20=m["Td20"], Tq20=TQ20))
        sexs.append(dict(idx=f"SEXS_{label}", syn=label, **SEXS))
        pss.append(dict(idx=f"PSS_{label}", avr=f"SEXS_{label}", **IEEEST))
        rowen.append(dict(idx=f"ROWEN_{label}", syn=label, Tn=tn,
                          **{k: num(v) for k, v in ROWEN.items()}))
        kp, ki = LFPI_GAINS[gains_col]
        lfpi.append(dict(idx=f"LFPI_{label}", gov=f"ROWEN_{label}", kp=kp, ki=ki,
                         kw=num(1000 * ki), **LFPI_LIMITS))

    sofc = []
    for label, bus, sn, p0 in cfg.get("sofcs", []):
        fc_bus = MT_BUS_OFFSET + bus
        buses.append(dict(idx=fc_bus, name=f"{label}_LV", Vn=MT_VN, v0=1.0, a0=0.0))
        lines.append(dict(idx=f"T{fc_bus}-{bus}", name=f"{label} transformer", bus1=fc_bus, bus2=bus,
                          r=num(MT_XFMR_R * S_BASE / sn), x=num(MT_XFMR_X * S_BASE / sn), b=0.0,
                          tap=1.0, trans=1))
        pv.append(dict(idx=f"PV_{label}", bus=fc_bus, p0=num(p0 / S_BASE), v0=1.0))
        sofc.append(dict(idx=label, bus=fc_bus, gen=f"PV_{label}", Sn=sn, Vn=MT_VN))

    notes = cfg["notes"] + [n.format(bus21=f"{bus21_kvar:g}") for n in COMMON_NOTES]
    if bus21_kvar != DEFAULT_BUS21_KVAR:
        notes.insert(0, f"Variant: bus 21 reactive load {bus21_kvar:g} kVAr "
                        f"(default {DEFAULT_BUS21_KVAR:g}).")
    return {
        "format": "dgenv-case",
        "schema_version": 1,
        "name": name,
        "title": cfg["title"],
        "source": "A. Al-Hinai, Multi-Agent Control and Operation of Electric Power "
                  "Distribution Systems, PhD dissertation, West Virginia University (c. 2005): "
                  "Appendix B Table B.1 "
                  "(feeder), Table C.1 (prime mover), Table C.3 (MT generators), Table 4.2 "
                  "(load-following gains), Table 4.4 and section 4.4.1 (dispatch); IEEE PES "
                  "Distribution Test Feeders, IEEE 37-node feeder (substation transformer). "
                  "Built by dgenv/cases/build_ieee37.py from dgenv/cases/data/"
                  "ieee37_appendix_b.csv.",
        "notes": notes,
        "system": {"mva": S_BASE, "freq": FREQ},
        "dynamics": {"load": {"p2p": 0.0, "p2i": 0.0, "p2z": 1.0,
                              "q2q": 0.0, "q2i": 0.0, "q2z": 1.0}},
        "Bus": buses,
        "Line": lines,
        "PQ": pq,
        "Slack": slack,
        "PV": pv,
        "GENROU": genrou,
        "SEXS": sexs,
        "IEEEST": pss,
        "ROWEN": rowen,
        "LFPI": lfpi,
        **({"SOFC": sofc} if sofc else {}),
    }


def dumps(case):
    """JSON with one list element (record or note) per line: readable and diff-friendly."""
    lines = []
    for key, val in case.items():
        if isinstance(val, list):
            body = ",\n".join("    " + json.dumps(v) for v in val)
            lines.append(f"  {json.dumps(key)}: [\n{body}\n  ]")
        else:
            lines.append(f"  {json.dumps(key)}: {json.dumps(val)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bus21-kvar", type=float, default=DEFAULT_BUS21_KVAR,
                    help="reactive load at bus 21 in kVAr (default 7; Table B.1 prints 70)")
    ap.add_argument("--csv", type=Path, default=CSV_PATH, help="Table B.1 transcription")
    ap.add_argument("--out-dir", type=Path, default=DATA_DIR, help="where to write the JSON")
    args = ap.parse_args(argv)

    branches, loads = read_csv(args.csv)
    suffix = "" if args.bus21_kvar == DEFAULT_BUS21_KVAR else f"_bus21q{args.bus21_kvar:g}"
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for name, cfg in CONFIGS.items():
        case = build_case(name + suffix, cfg, branches, loads, args.bus21_kvar)
        path = args.out_dir / f"{name}{suffix}.json"
        path.write_text(dumps(case))
        p_kw = sum(r["p0"] for r in case["PQ"]) * 1000 * S_BASE
        q_kvar = sum(r["q0"] for r in case["PQ"]) * 1000 * S_BASE
        print(f"wrote {path} (load {p_kw:.1f} kW + j{q_kvar:.1f} kVAr)")


if __name__ == "__main__":
    main()
