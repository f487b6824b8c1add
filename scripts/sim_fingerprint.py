"""Behaviour lock of the simulator: a fingerprint of every recorded array of a fixed study.

Every shipped case (``dgenv/cases/data``) and three variants that exercise models no shipped
case uses (``wscc9`` with a GAST, or a TGOV1, on each machine, ``wscc9`` with an IEEEST on each
EXST1) run one batch of five scenarios for 1.5 s:

0. a 3-phase bolted fault at the ``bus2`` end of the middle line, 80 ms, cleared by tripping
   the line;
1. the same fault with a changed controller setting (``set_param``): the stabiliser gain
   ``KS`` doubled where the case has an IEEEST, else the gain of the first exciter (or the
   first governor's droop or PI gain) changed;
2. a line-to-ground fault (PST code 1) through 0.01 pu at the same place, kept (not cleared
   by a trip) and removed after 100 ms;
3. a trip of the last machine slot (``GenSwitch``) at 0.2 s;
4. a 30 % step of every load at 0.2 s.

For each case the JSON holds the integration step, the step limit and its label, the status
and stop time of each scenario, the speed integral ``j_speed``, and for every recorded array
(``delta``, ``omega``, ``vt``, ``pe``, ``qe``, ``vphasor``) its SHA-256, shape and largest
absolute finite value; the initial state derivatives' largest magnitude; the eigenvalues of
the linearisation's state matrix ``A`` (SHA-256), its state names (SHA-256) and eigenvalues
(values: LAPACK's last bits vary from run to run, so the test compares them to 1e-9 of the
largest), and the SHA-256 of the ANDES export of the case.

``tests/test_sim_fingerprint.py`` reruns the study and requires equal hashes: a refactor of
the simulator must leave every trajectory bit-identical. Compiled code may round differently
on another CPU model (its instruction set and math library), so the file records the CPU it
was made on (LLVM host name). Kernels compiled in the running process and the same kernels
loaded from numba's cache give the same bits (``dgenv.sim.jit``), and the test checks that too.

Usage: ``python scripts/sim_fingerprint.py [OUT.json] [--part K/N]`` (default: every case, printed to
stdout; ``--part K/N``: the cases of every N-th group of cases that share a model set, from number K).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from dgenv.cases import load_case  # noqa: E402
from dgenv.cases.andes_export import to_andes  # noqa: E402
from dgenv.cases.loader import list_cases  # noqa: E402
from dgenv.sim.engine import Simulator, step_limit  # noqa: E402
from dgenv.sim.events import Fault, GenSwitch, LineSwitch, LoadStep  # noqa: E402
from dgenv.sim.models import REGISTRY  # noqa: E402

T_END = 1.5
RECORDED = ("delta", "omega", "vt", "pe", "qe", "vphasor")


def _sha(a) -> str:
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _max_abs(a) -> float:
    v = np.abs(np.asarray(a))
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else float("nan")


def variants() -> dict:
    """``{name: case}``: the shipped cases and the three model variants (see the module docstring)."""
    out = {name: load_case(name) for name in list_cases()}
    data = load_case("wscc9").to_dict()
    data["GAST"] = [{"idx": f"GAST_{g}", "syn": g, "Tn": 250.0, "R": 0.05, "VMAX": 1.2, "VMIN": 0.0,
                     "KT": 2.0, "AT": 1.2, "T1": 0.4, "T2": 0.1, "T3": 3.0, "Dt": 0.0} for g in ("G1", "G2", "G3")]
    out["wscc9+GAST"] = load_case(data)
    data = load_case("wscc9").to_dict()
    data["IEEEST"] = [{"idx": f"PSS_{r['syn']}", "avr": r["idx"], "KS": 2.0, "T1": 0.2, "T2": 0.05,
                       "T3": 0.2, "T4": 0.05, "T5": 3.0, "T6": 3.0} for r in data["EXST1"]]
    out["wscc9+IEEEST"] = load_case(data)
    data = load_case("wscc9").to_dict()
    data["TGOV1"] = [{"idx": f"TG_{g}", "syn": g, "Tn": 250.0, "R": 0.05, "VMAX": 1.2, "VMIN": 0.0, "T1": 0.5,
                      "T2": 1.0, "T3": 5.0, "Dt": 0.1} for g in ("G1", "G2", "G3")]
    out["wscc9+TGOV1"] = load_case(data)
    return out


def _setting_change(case):
    """``(model, idx, field, value)`` of the controller setting changed in scenario 1."""
    for model, field, scale in (("IEEEST", "KS", 2.0), ("SEXS", "K", 0.5), ("EXST1", "KA", 0.5),
                                ("LFPI", "kp", 2.0), ("GAST", "R", 2.0), ("TGOV1", "R", 2.0)):
        recs = case.records(model)
        if recs:
            return model, recs[0]["idx"], field, recs[0][field] * scale
    return None


def fingerprint_case(case) -> dict:
    sim = Simulator(case, batch=5, record="all")
    sys_ = sim.system
    net = sys_.net
    k = len(net.line_ids) // 2
    while int(net.line_to[k]) in set(sys_.infinite_bus.tolist()) or not net.line_in_service[k]:
        k = (k + 1) % len(net.line_ids)
    bus = net.bus_ids[int(net.line_to[k])]
    line = net.line_ids[k]
    trip = [Fault(bus, 0.1, 0.18), LineSwitch(line, 0.18)]
    sim.add_events(trip, [0, 1])
    sim.add_events([Fault(bus, 0.1, 0.2, r=0.01, code=1)], [2])
    sim.add_events([GenSwitch(sys_.gen_ids[-1], 0.2)], [3])
    sim.add_events([LoadStep(0.2, 1.3)], [4])
    change = _setting_change(case)
    if change is not None:
        sim.set_param(*change[:3], change[3], scenarios=[1])
    dx0 = sim.derivatives(0)
    tr = sim.run(T_END)
    h_max, mode = step_limit(sys_)
    out = {
        "dt": sim.dt,
        "step_limit": [h_max, mode],
        "fault": {"bus": str(bus), "line": str(line)},
        "set_param": None if change is None else [str(v) for v in change[:3]] + [float(change[3])],
        "status": [int(s) for s in sim.status],
        "t_stop": [None if not np.isfinite(t) else float(t) for t in sim.t_stop],
        "j_speed": _sha(sim.j_speed),
        "dxdt0_max": _max_abs(dx0),
        "t": _sha(tr.t),
        "arrays": {name: {"sha256": _sha(getattr(tr, name)), "shape": list(np.shape(getattr(tr, name))),
                          "max_abs": _max_abs(getattr(tr, name))} for name in RECORDED},
    }
    from dgenv.smallsignal import linearise

    res = linearise(case, check_equilibrium=False)
    out["states"] = hashlib.sha256("\n".join(res.states).encode()).hexdigest()
    out["A"] = _sha(res.A)
    lam = res.eigenvalues[np.lexsort((res.eigenvalues.imag, res.eigenvalues.real))]
    out["eigenvalues"] = [[float(z.real), float(z.imag)] for z in lam]
    exported, _ = to_andes(case.to_dict())
    out["andes_export"] = hashlib.sha256(json.dumps(exported, sort_keys=True, default=str).encode()).hexdigest()
    return out


def _by_model_set(cases: dict) -> list:
    """The case names grouped by the typed models their records name (the cases of one group
    share a compiled kernel, ``dgenv.sim.kernels``), groups and names in sorted order."""
    groups = {}
    for name, case in cases.items():
        key = tuple(sorted(m for m, s in REGISTRY.items() if s.typed and case.records(m)))
        groups.setdefault(key, []).append(name)
    return [sorted(groups[k]) for k in sorted(groups)]


def fingerprint(part: int = 0, parts: int = 1) -> dict:
    """The fingerprint of the cases of every ``parts``-th model-set group from number ``part``
    (all cases by default: the test takes two shares in two processes at once, each compiling
    its own sets)."""
    import llvmlite.binding as llvm

    cases = variants()
    names = [n for k, group in enumerate(_by_model_set(cases)) if k % parts == part for n in group]
    return {"cpu": llvm.get_host_cpu_name(), "t_end": T_END,
            "cases": {name: fingerprint_case(cases[name]) for name in names}}


def main(argv=None) -> int:
    """``[OUT.json] [--part K/N]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    part, parts = 0, 1
    if "--part" in argv:
        i = argv.index("--part")
        part, parts = (int(v) for v in argv[i + 1].split("/"))
        del argv[i:i + 2]
        if not 0 <= part < parts:
            raise SystemExit(f"--part: K/N needs 0 <= K < N, got {part}/{parts}")
    text = json.dumps(fingerprint(part, parts), indent=1, sort_keys=True) + "\n"
    if argv:
        Path(argv[0]).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
