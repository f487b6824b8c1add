"""Simulator speed: dgenv against ANDES on the same IEEE-37 (3 MT) fault, in one run.

Scenario: ``ieee37_3mt`` without the ROWEN/LFPI prime movers (ANDES has neither; constant
torque in both tools), a 100 ms fault (x = 1e-4 pu) at bus 4, the end of line 4-5, line kept,
5 s simulated. Timed: the time-domain simulation only (ANDES ``TDS.run``, dgenv
``Simulator.run`` after a warm-up that compiles the kernel), best of ``repeat`` runs.

Reported: ANDES at its default step (1/30 s) and at dgenv's default step for the case
(``engine.choose_step``: 5 ms here); dgenv single-scenario time
and ``ratio_single`` (ANDES default step / dgenv); batched throughput (scenario-seconds per
wall second) for B = 1, 64, 1024 with clearing times spread over 50-150 ms, and
``ratio_batched`` (dgenv B = 1024 throughput / ANDES default-step throughput). Every size's
sample is ``1024 / B`` calls, so that each runs the same 1,024 scenarios (the best of a few
short calls would catch faster moments of a shared machine than the best of as many long ones);
the best of ``repeat`` samples counts. The samples are taken in rounds: every batch size, then
B = 1024 on one thread, then ANDES at its default step, so that the sizes, the ratio's two sides
and ``thread_gain`` (B = 1024 on every thread over one thread: what the other cores gave in this
run) are measured in the same minutes (on a shared machine the load drifts between minutes).
Accuracy: the
largest rotor-angle and speed error of each run against a fine-step reference (dgenv RK4 at
0.25 ms, itself validated against ANDES in tests/test_validation_andes.py). The per-case
speeds (``_case_speeds``) fault the line of each case profile's ``sim_bench_line``
(:data:`dgenv.cases.profiles.PROFILES`).
"""

from __future__ import annotations

import time

import numpy as np

from ..cases import load_case
from ..cases.profiles import PROFILES, cases_where
from ..sim.engine import Simulator
from ..sim.events import line_fault
from .common import Stages, machine

T_END = 5.0
FAULT = dict(a=4, b=5, t_on=1.0, t_off=1.1, mode="keep", x=1e-4)

def _events(net, t_off=FAULT["t_off"]):
    return line_fault(net, FAULT["a"], FAULT["b"], FAULT["t_on"], t_off, FAULT["mode"], x=FAULT["x"])


def _dgenv_run(case, batch, dt=None, record="gens", clear=None, num_threads=None):
    sim = Simulator(case, batch=batch, dt=dt, record=record, num_threads=num_threads)
    clear = np.full(batch, FAULT["t_off"]) if clear is None else clear
    for b in range(batch):
        sim.add_events(_events(sim.system.net, float(clear[b])), scenarios=[b])
    t0 = time.perf_counter()
    traj = sim.run(T_END)
    return time.perf_counter() - t0, traj


def _sample(case, batch, scenarios, num_threads=None):
    """Wall time, s, of ``scenarios // batch`` calls of ``batch`` scenarios each (clearing times
    spread over 50-150 ms), so that every batch size's sample runs the same scenarios."""
    clear = FAULT["t_on"] + np.linspace(0.05, 0.15, batch)
    return sum(_dgenv_run(case, batch, clear=clear, num_threads=num_threads)[0]
               for _ in range(scenarios // batch))


def _errors(t, delta, omega, ref):
    d = np.array([np.interp(t, ref.t, ref.delta[0, :, k]) for k in range(ref.delta.shape[2])]).T
    w = np.array([np.interp(t, ref.t, ref.omega[0, :, k]) for k in range(ref.omega.shape[2])]).T
    mask = np.ones_like(t, dtype=bool)
    for te in (FAULT["t_on"], FAULT["t_off"]):
        mask &= np.abs(t - te) > 0.07      # one ANDES default step either side of the events
    return {"angle_deg": float(np.degrees(np.abs(delta - d)[mask].max())),
            "speed_pu": float(np.abs(omega - w)[mask].max())}


def _case_speeds(repeat: int) -> dict:
    """Single-scenario wall time per simulated second of the full cases (with their prime
    movers and controllers) on a 50 ms fault each (at the line of the case profile's
    ``sim_bench_line``), and the ratio to ``ieee37_3mt``."""
    faults = {c: PROFILES[c].sim_bench_line for c in cases_where("sim_bench_line")}
    out = {}
    for name, (a, b) in faults.items():
        case = load_case(name)

        def once():
            sim = Simulator(case, record="gens")
            sim.add_events(line_fault(sim.system.net, a, b, 1.0, 1.05, "keep"))
            t0 = time.perf_counter()
            sim.run(T_END)
            return time.perf_counter() - t0, sim.dt

        once()
        wall, dt = min(once() for _ in range(repeat))
        out[name] = {"dt_s": dt, "wall_s_per_sim_s": wall / T_END}
    base = out["ieee37_3mt"]["wall_s_per_sim_s"]
    for v in out.values():
        v["ratio_to_ieee37_3mt"] = v["wall_s_per_sim_s"] / base
    return out


def run_bench(quick: bool = False, repeat: int = 3, progress: bool = True) -> dict:
    """Measure and return the benchmark record (see the module docstring); ``progress``: a bar of
    the stages on stderr."""
    sizes = (1, 8) if quick else (1, 64, 1024)
    stages = Stages(["compile", "reference", "single"] + [f"round {r + 1}" for r in range(repeat)] + ["cases", "ANDES"],
                    "dgenv bench", progress)
    try:
        return _run_bench(quick, repeat, sizes, stages)
    finally:
        stages.close()


def _run_bench(quick, repeat, sizes, stages) -> dict:
    case = load_case("ieee37_3mt", without=("LFPI", "ROWEN"))
    stages.next("compile")
    _dgenv_run(case, 2)                                  # compile
    stages.next("reference")
    _, ref = _dgenv_run(case, 1, dt=0.00025)
    out = {"scenario": "ieee37_3mt (no ROWEN/LFPI), 100 ms fault at bus 4 (line 4-5 kept), 5 s",
           "machine": machine()}
    stages.next("single")
    single = min(_dgenv_run(case, 1)[0] for _ in range(repeat))
    _, tr = _dgenv_run(case, 1)
    dt = Simulator(case, record="none").dt
    out["dgenv"] = {"dt_s": dt, "wall_s": single,
                    "error_vs_fine": _errors(tr.t, tr.delta[0], tr.omega[0], ref)}
    andes_once = _andes_runner(case)
    big = sizes[-1]
    walls = {b: [] for b in sizes}
    andes_default, one_thread = [], []
    for r in range(repeat):                              # rounds: every size, then one thread and ANDES
        stages.next(f"round {r + 1}")
        for b in sizes:
            walls[b].append(_sample(case, b, big))
        one_thread.append(_sample(case, big, big, num_threads=1))
        if andes_once is not None:
            andes_default.append(andes_once(None))
    thr = {str(b): big * T_END / min(walls[b]) for b in sizes}
    out["dgenv"]["throughput_scenario_s_per_s"] = thr
    single_thread = big * T_END / min(one_thread)
    out["dgenv"]["throughput_one_thread_scenario_s_per_s"] = {str(big): single_thread}
    out["dgenv"]["thread_gain"] = thr[str(big)] / single_thread    # what the other cores gave in this run
    stages.next("cases")
    out["cases"] = _case_speeds(repeat)
    stages.next("ANDES")
    if andes_once is None:       # pragma: no cover - ANDES is a test extra
        out["andes"] = None
        return out
    andes = {"default": _andes_record(andes_default, tr.gen_ids, ref)}
    if not quick:
        andes["dgenv_step"] = _andes_record([andes_once(dt)], tr.gen_ids, ref)
    out["andes"] = andes
    a = andes["default"]["wall_s"]
    out["ratio_single"] = a / single
    out["ratio_batched"] = thr[str(big)] / (T_END / a)
    out["ratio_batched_B"] = int(big)
    return out


def _andes_runner(case):
    """A function ``step -> ANDES run record`` of the benchmark's fault on ``case`` (``step``
    None: ANDES's default), or None without ANDES."""
    try:
        from ..validation.andes_run import run_andes
        from ..validation.compare import to_andes_events
    except ImportError:          # pragma: no cover - ANDES is a test extra
        return None
    events = to_andes_events(_events(Simulator(case, record="none").system.net))
    data = case.to_dict()
    return lambda step: run_andes(data, events, T_END, step)


def _andes_record(runs, gens, ref) -> dict:
    """The fastest of ``runs`` (ANDES run records): its step, wall time, warnings flag and errors."""
    best = min(runs, key=lambda r: r["tds_wall_s"])
    delta = np.column_stack([best[f"{g}.delta_rad"] for g in gens])
    omega = np.column_stack([best[f"{g}.omega_pu"] for g in gens])
    return {"tstep_s": best["tstep"], "wall_s": best["tds_wall_s"], "suspect": best["suspect"],
            "error_vs_fine": _errors(best["t"], delta, omega, ref)}
