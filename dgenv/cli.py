"""Command line: ``dgenv simulate``, ``dgenv case show|export|list``, ``dgenv cct``, ``dgenv design``,
``dgenv eig``, ``dgenv database``, ``dgenv play``, ``dgenv benchmark``, ``dgenv headroom``, ``dgenv reproduce``,
``dgenv bench``, ``dgenv study``."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys

SIMULATE_EXIT_CODES = """exit codes: 0 the run is stable (every machine in step; an island's frequency
within 1 +- 0.05 pu); 3 it is not (loss of synchronism, island frequency outside the band) or the
engine stopped it (rotor speed out of range, non-finite state); 2 the arguments or the case were
refused (one line on stderr, nothing written); 130 interrupted (Ctrl-C)."""


def _bus_id(text: str):
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        return text


def _parse_fault(spec: str):
    """``bus=N`` -> ("bus", N); ``line=A-B`` -> ("line", (A, B))."""
    kind, sep, value = spec.partition("=")
    if not sep or kind not in ("bus", "line") or not value:
        raise argparse.ArgumentTypeError(f"--fault: expected bus=N or line=A-B, got {spec!r}")
    if kind == "bus":
        return ("bus", _bus_id(value))
    a, sep, b = value.partition("-")
    if not sep or not a or not b:
        raise argparse.ArgumentTypeError(f"--fault: expected line=A-B, got {spec!r}")
    return ("line", (_bus_id(a), _bus_id(b)))


def build_fault_events(net, fault, t_fault, t_clear, mode, r=0.0, x=0.0, code=0):
    """Events for a CLI disturbance spec (see ``_parse_fault``; ``code``: PST codes 0-5)."""
    from .sim.events import PST_CODES, Fault, pst_disturbance

    if code not in PST_CODES:
        raise ValueError(f"--code {code}: must be one of 0-5 ({PST_CODES})")
    kind, where = fault
    if kind == "bus":
        if where not in net.bus_index:
            raise ValueError(f"--fault bus={where}: no such bus")
        if code == 5:
            return pst_disturbance(net, 5, where, t_on=t_fault, t_off=t_clear)
        if code == 4:
            raise ValueError("--code 4 (loss of line) needs --fault line=A-B")
        if mode == "trip":
            raise ValueError("--clear-mode trip needs a line fault (line=A-B): a bus fault opens no line")
        return [Fault(where, t_fault, t_clear, r, x, code)]
    if code == 5:
        raise ValueError("--code 5 (loss of load) needs --fault bus=N")
    return pst_disturbance(net, code, where[0], where[1], t_fault, t_clear, mode, r, x)


VERDICT_DRIFT_S = 5.0   # s: an island whose frequency trend leaves 1 +- 0.05 pu within this is unstable


def run_verdict(sim, traj, scenario: int = 0, last_event_s: float = 0.0) -> tuple:
    """``(text, stable)``: the transient-stability verdict of one simulated scenario
    (:func:`dgenv.metrics.verdict`, with an island still drifting out of the band within
    :data:`VERDICT_DRIFT_S` counted as unstable, judged from ``last_event_s``) in words, with the
    frequency (Hz) of every island that has no infinite bus (unless the whole case is one such
    island), from its machines' mean speed at the end of the run."""
    import numpy as np

    from .metrics import islands, verdict

    v = verdict(sim, traj, scenario, drift_s=VERDICT_DRIFT_S, last_event_s=last_event_s)
    if v["verdict"] == "diverged":
        return v["detail"] if v["detail"].startswith("stopped") else f"stopped: {v['detail']}", False
    system = sim.system
    parts = []
    found = islands(sim, scenario)
    for isl in found:
        if isl["infinite_bus"] or not isl["machines"] or (len(found) == 1 and not len(system.infinite_bus)):
            continue
        w = traj.omega[scenario, -1, isl["machines"]]
        names = ", ".join(str(system.gen_ids[g]) for g in isl["machines"])
        parts.append(f"{names} at {float(np.mean(w)) * system.case.freq:.2f} Hz")
    islanded = f"islanded: {'; '.join(parts)}" if parts else ""
    if v["verdict"] == "stable":
        return (f"{islanded}, in step, frequency within 1 +- 0.05 pu" if islanded else "stable"), True
    if v["verdict"] == "frequency" and "rate_pu_per_s" in v:
        hz = v["rate_pu_per_s"] * system.case.freq
        return (f"unstable: {islanded}, frequency drifting at {hz:+.2f} Hz/s (out of 1 +- 0.05 pu within "
                f"{VERDICT_DRIFT_S:g} s)"), False
    if v["verdict"] == "frequency":
        return f"unstable: {islanded}, frequency outside 1 +- 0.05 pu", False
    return f"unstable: {v['verdict']}, {v['detail']}" + (f" ({islanded})" if islanded else ""), False


SIMULATE_PIECE_S = 2.0    # s of simulated time per kernel call of ``dgenv simulate``


def _finite(option: str, value: float) -> float:
    """``value`` if it is a finite number, else a ValueError naming ``option``."""
    import math

    if not math.isfinite(value):
        raise ValueError(f"{option}: must be a finite number, got {value}")
    return value


def _output_file(option: str, path) -> None:
    """Refuse an output ``path`` that is a directory (parent folders are created on writing)."""
    import os

    if path and os.path.isdir(path):
        raise ValueError(f"{option} {path}: is a directory; give a file name")


def cmd_simulate(args) -> int:
    import numpy as np

    from .cases import load_case
    from .cases.transform import scale_loads
    from .sim.engine import Simulator, available_memory
    from .sim.plotting import plot_trajectory
    from .sim.powerflow import PowerFlowError

    for opt in ("t_fault", "t_clear", "t_end", "fault_r", "fault_x", "load_scale"):
        _finite("--" + opt.replace("_", "-"), getattr(args, opt))
    if args.dt is not None:
        _finite("--dt", args.dt)
    if not args.load_scale > 0:
        raise ValueError(f"--load-scale: must be > 0, got {args.load_scale:g}")
    _output_file("--out", args.out)
    _output_file("--plot", args.plot)
    if not 0 <= args.t_fault < args.t_clear < args.t_end:
        raise ValueError(f"times must satisfy 0 <= --t-fault ({args.t_fault}) < --t-clear ({args.t_clear}) "
                         f"< --t-end ({args.t_end})")
    case = load_case(args.case)
    try:
        if args.load_scale != 1.0:
            case = scale_loads(case, args.load_scale)
        sim = Simulator(case, dt=args.dt, parallel=False)     # one scenario: no thread pool (nor its compile)
    except PowerFlowError as exc:
        scaled = f"--load-scale {args.load_scale:g}: " if args.load_scale != 1.0 else ""
        raise ValueError(f"{scaled}{exc}") from None
    # about three times the run's records at the peak: kept records that grow move into room twice their
    # size (old and new arrays together), and the CSV table then sits beside arrays at most twice the run
    need, avail = 3 * sim.record_bytes(args.t_end), available_memory()
    if need > avail:
        raise ValueError(f"--t-end {args.t_end:g}: {round(args.t_end / sim.dt)} steps of {sim.dt:g} s need about "
                         f"{need / 2**30:.1f} GiB of memory, {avail / 2**30:.1f} GiB is available")
    if args.design:
        from .baselines.gpso import apply_settings, load_design

        design = load_design(args.design)
        if design["case"].split("@")[0] != case.name.split("@")[0]:
            raise ValueError(f"--design {args.design}: designed for case {design['case']}, not {case.name}")
        apply_settings(sim, design["settings"])
    events = build_fault_events(sim.system.net, args.fault, args.t_fault, args.t_clear, args.clear_mode,
                                args.fault_r, args.fault_x, args.code)
    sim.add_events(events)
    steps = args.t_end / sim.dt
    if abs(steps - round(steps)) > 1e-6:
        raise ValueError(f"--t-end {args.t_end:g}: not a whole number of steps of dt = {sim.dt:g} s (the nearest: "
                         f"{np.floor(steps) * sim.dt:.6g} s or {np.ceil(steps) * sim.dt:.6g} s)")
    total, piece = round(steps), max(1, round(SIMULATE_PIECE_S / sim.dt))
    done = 0
    while done < total:        # in pieces: Ctrl-C is seen between two (the compiled kernel ignores it)
        n = min(piece, total - done)
        sim.advance(n * sim.dt)
        done += n
    traj = sim.trajectory()
    traj.to_csv(args.out)
    text, stable = run_verdict(sim, traj, last_event_s=args.t_clear)
    print(f"{case.name}: {text}; wrote {args.out} ({len(traj.t)} rows)")
    if args.plot:
        kind, where = args.fault
        bus = where if kind == "bus" else where[0]
        title = (f"{case.name}: fault at {kind} {where if kind == 'bus' else '-'.join(map(str, where))}, "
                 f"{args.t_fault:g}-{args.t_clear:g} s, clear mode {args.clear_mode}")
        plot_trajectory(traj, args.plot, title=title, buses=(bus,))
        print(f"wrote {args.plot}")
    return 0 if stable else 3


def cmd_case(args) -> int:
    from .cases import list_cases, load_case

    if args.action == "list":
        for name in list_cases():
            print(name)
        return 0
    case = load_case(args.case)
    if args.action == "show":
        import numpy as np

        from .sim.network import Network
        from .sim.powerflow import solve_power_flow

        net = Network(case)
        pf = solve_power_flow(case, net)
        print(f"{case.name}: {case.title}")
        print(f"base {case.mva:g} MVA, {case.freq:g} Hz; power flow converged in {pf.iterations} iterations, "
              f"mismatch {pf.mismatch:.2e} pu")
        print(f"{'bus':>6} {'Vn kV':>8} {'V pu':>9} {'angle deg':>10} {'load P':>9} {'load Q':>9}")
        for i, bid in enumerate(net.bus_ids):
            print(f"{str(bid):>6} {net.vn_kv[i]:8.3f} {abs(pf.v[i]):9.5f} {np.degrees(np.angle(pf.v[i])):10.4f} "
                  f"{net.load_s[i].real:9.5f} {net.load_s[i].imag:9.5f}")
        print("generators (system base pu):")
        for gid, s in pf.gen_s.items():
            print(f"  {gid}: P {s.real:.6f}  Q {s.imag:.6f}")
        gen_p = sum(s.real for s in pf.gen_s.values())
        print(f"total load {net.load_s.sum().real:.6f} + j{net.load_s.sum().imag:.6f} pu; "
              f"generation {gen_p:.6f} pu; losses {gen_p - net.load_s.sum().real:.6f} pu")
        return 0
    if args.action == "export":
        from .cases.andes_export import write_andes

        if args.to != "andes":
            raise ValueError(f"--to: only 'andes' is supported, got {args.to!r}")
        _output_file("--out", args.out)
        warnings = write_andes(case.to_dict(), args.out)
        for w in warnings or []:
            print(f"warning: {w}", file=sys.stderr)
        print(f"wrote {args.out}")
        return 0
    raise ValueError(args.action)


def cmd_bench(args) -> int:
    if args.cold_start:
        from .speed.cold_start import cold_start_bench

        result = cold_start_bench(progress=not args.json)
    elif args.train:
        from .speed.training import train_bench

        result = train_bench(args.task, args.train_steps, quick=args.quick)
    elif args.env:
        from .speed.environments import env_bench

        result = env_bench(quick=args.quick)
    elif args.gpso:
        from .speed.gpso import gpso_bench

        result = gpso_bench(progress=not args.json)
    else:
        from .speed.simulator import run_bench

        result = run_bench(quick=args.quick)
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


CCT_MIN_CLEAR = 0.02    # s: the shortest clearing time ``dgenv cct`` tries


def cmd_cct(args) -> int:
    import csv
    import io

    from .atomic import write_text_atomic
    from .cases import load_case
    from .cct import cct_map

    _finite("--max-clear", args.max_clear)
    _finite("--t-end", args.t_end)
    if not args.max_clear > CCT_MIN_CLEAR:
        raise ValueError(f"--max-clear: must be > {CCT_MIN_CLEAR:g} s (the shortest clearing time tried), "
                         f"got {args.max_clear:g}")
    if not args.t_end > args.max_clear:
        raise ValueError(f"--t-end: must be > --max-clear ({args.max_clear:g} s), got {args.t_end:g}")
    modes = tuple(m.strip() for m in args.modes.split(","))
    bad = [m for m in modes if m not in ("trip", "keep")]
    if bad or not modes:
        raise ValueError(f"--modes: trip and/or keep, comma separated, got {args.modes!r}")
    _output_file("--out", args.out)
    case = load_case(args.case)
    rows = cct_map(case, t_fault=0.1, lo=CCT_MIN_CLEAR, hi=args.max_clear, t_end=args.t_end, modes=modes)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["a", "b", "mode", "cct_s", "verdict_above"])
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(args.out, buf.getvalue())
    finite = [r["cct_s"] for r in rows if 0 < r["cct_s"] < float("inf")]
    print(f"{case.name}: {len(rows)} fault locations x modes; shortest finite CCT "
          f"{min(finite) if finite else float('nan'):.3f} s; wrote {args.out}")
    return 0


def cmd_reproduce(args) -> int:
    from .reproduce import STUDIES

    if args.name not in STUDIES:
        raise ValueError(f"unknown study {args.name!r}; available: {', '.join(sorted(STUDIES))}")
    out = STUDIES[args.name](args.out)
    checks = out.get("checks", {})
    for k, v in checks.items():
        print(f"{'pass' if v else 'FAIL'}  {k}")
    print(f"wrote {args.out}/report.md")
    return 0 if all(checks.values()) else 1


def main(argv=None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); return the exit code (2: an
    argument, case or file refused, with one line on stderr; 130: interrupted by Ctrl-C)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("dgenv: interrupted", file=sys.stderr)
        return 130


# commands that other modules register (their ``add_cli``): name -> (module, help). A module is
# imported only when its command is the one given, so that ``dgenv --help``, an argument error and
# the commands above do not wait for torch, numba or gymnasium to load.
EXTERNAL_COMMANDS = {
    "design": ("baselines.design_cli", "design controllers with GPSO (batched nonlinear simulation)"),
    "eig": ("smallsignal", "small-signal analysis: eigenvalues, damping, dominant states"),
    "database": ("baselines.controller_db", "build (GPSO per fault class, resumable) or show a controller database"),
    "play": ("envs.play", "record one environment episode as a GIF"),
    "classifier": ("baselines.classifier", "disturbance classifier of the local agents (Table 4.7 and modern)"),
    "benchmark": ("policy_benchmark", "run policies on the same frozen scenarios; CSV, markdown table, plot"),
    "headroom": ("headroom", "hindsight oracle per scenario: the best the action set can reach"),
    "tune-time-only": ("time_only", "tune the time-only reference schedule on the train set"),
    "study": ("study", "train and evaluate algorithms over seeds; rliable statistics, report and plots"),
    "warmup": ("warmup", "compile every kernel into numba's cache once (two processes)"),
}


LONG_COMMANDS = frozenset({"reproduce", "bench", "design", "database", "classifier", "benchmark", "headroom",
                           "tune-time-only", "study"})
"""Commands that run for minutes on compiled kernels: on a machine without a finished compile they
compile what they use in the process (and so do their child processes) instead of starting
uncompiled while a background process compiles (``dgenv.sim.tiers``), which suits a first
``simulate`` or environment step."""


def _compiled_from_the_start() -> None:
    os.environ.setdefault("DGENV_JIT", "inline")
    if os.environ["DGENV_JIT"] == "inline":
        from .sim import tiers

        tiers.use_compiled()


# the studies of ``dgenv reproduce`` (``dgenv.reproduce.STUDIES``, kept in step by a test), one line
# each for ``dgenv reproduce --help`` without importing the studies
STUDY_HELP = {
    "table-4.9": "the reference MAS on Table 4.8's faults A-N: Table 4.9's J_LCA and LES (main job, 1-2 min)",
    "section-4.4.2": "the MAS with stored and missing controllers, the global agent learning them",
    "section-4.4.1": "the MAS on the 2-MT feeder, faults near buses 30, 1 and 10 (1-2 min)",
    "chapter-5": "the MAS on the all-electric ship, faults near buses 1 and 3 (about 45 s)",
    "section-4.2": "load following of the microturbines, Tables 4.3/4.4",
    "section-4.3": "microturbine and fuel cell under faults, conditions 1-3",
    "aens-open-loop": "the ship's chapter-5 faults with fixed controllers",
    "section-3-pso": "PSO variants on the test functions, Tables 3.1-3.4 (20 seeds each)",
    "section-3.4.5": "guided PSO on the nonlinear model against PSO on the linearisation",
}


class _HelpFormatter(argparse.HelpFormatter):
    """Help that shows every option's default: ``(default: X)`` is appended to an option's help
    unless it names its default already or has none (None, a flag's False)."""

    def _get_help_string(self, action):
        text, default = action.help or "", action.default
        none = default is None or default is False or default is argparse.SUPPRESS or (
            isinstance(default, (str, list, tuple)) and not default)
        if "default" in text or none or not action.option_strings or action.required:
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """``ArgumentParser`` with :class:`_HelpFormatter` unless another formatter is asked for."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """``warnings.showwarning`` of the command line: one line on stderr, no source location."""
    print(f"dgenv: warning: {' '.join(str(message).split())}", file=sys.stderr)


def _main(argv) -> int:
    import warnings

    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        return _run(argv)


def _run(argv) -> int:
    parser = _Parser(prog="dgenv", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("simulate", help="simulate a fault on a case, write CSV (and a plot)",
                       epilog=SIMULATE_EXIT_CODES)
    p.add_argument("case", help="shipped case name or path to a case JSON file")
    p.add_argument("--fault", required=True, type=_parse_fault, help="bus=N or line=A-B (fault at the A end)")
    p.add_argument("--t-fault", type=float, required=True, help="fault time, s")
    p.add_argument("--t-clear", type=float, required=True, help="clearing time, s")
    p.add_argument("--clear-mode", choices=("trip", "keep"), default="trip",
                   help="trip: fault removed and line opened; keep: fault removed, line kept")
    p.add_argument("--code", type=int, default=0,
                   help="PST disturbance code: 0 3-phase, 1 LG, 2 LLG, 3 LL, 4 loss of line (opened at "
                        "--t-fault, reclosed at --t-clear), 5 loss of load at bus=N (restored at --t-clear)")
    p.add_argument("--fault-r", type=float, default=0.0, help="fault resistance, pu system base (0: bolted)")
    p.add_argument("--fault-x", type=float, default=0.0, help="fault reactance, pu system base (0: bolted)")
    p.add_argument("--load-scale", type=float, default=1.0, help="scale every load (new power flow)")
    p.add_argument("--t-end", type=float, required=True, help="end time, s")
    p.add_argument("--dt", type=float, default=None, help="integration step, s (default: chosen from the models)")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.add_argument("--plot", help="PNG file to write")
    p.add_argument("--design", help="design JSON (dgenv design) whose controller settings are applied")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("case", help="inspect or export shipped cases")
    p.add_argument("action", choices=("list", "show", "export"),
                   help="list: the shipped cases; show: a case's power-flow summary; export: write it for "
                        "another tool (--to andes --out FILE)")
    p.add_argument("case", nargs="?", help="case name or path")
    p.add_argument("--to", default="andes", help="export format (andes)")
    p.add_argument("--out", help="output file for export")
    p.set_defaults(func=cmd_case)

    p = sub.add_parser("bench", help="speed benchmark against ANDES (prints JSON)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="smaller batches, for smoke tests")
    p.add_argument("--env", action="store_true", help="environment steps/s with random actions (single and N = 64)")
    p.add_argument("--gpso", action="store_true",
                   help="the GPSO case instead: 50 particles x 50 generations, 18 PSS parameters on ieee37_3mt")
    p.add_argument("--train", action="store_true",
                   help="training speed: native batched PPO against SB3 + SuperSuit on --task, same network, same run")
    p.add_argument("--cold-start", dest="cold_start", action="store_true",
                   help="seconds to the first env step and to a 5 s simulate, child processes with an empty "
                        "numba cache (cold) and then with its cache (warm)")
    p.add_argument("--task", default="ieee37_3mt_v0", help="task of --train (default: ieee37_3mt_v0)")
    p.add_argument("--train-steps", dest="train_steps", type=int, default=None,
                   help="agent-steps of each trainer for --train (default: 73,728; with --quick 24,576)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("cct", help="critical clearing time of every fault location, both clearing modes")
    p.add_argument("case", help="shipped case name or path")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.add_argument("--modes", default="trip,keep", help="clearing modes, comma separated")
    p.add_argument("--max-clear", type=float, default=1.0, help="longest clearing time tried, s")
    p.add_argument("--t-end", type=float, default=3.0, help="simulated time after the fault, s")
    p.set_defaults(func=cmd_cct)

    command = next((a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")), None)
    for name, (module, help_) in EXTERNAL_COMMANDS.items():
        if name == command:
            mod = importlib.import_module(f".{module}", __package__)
            mod.add_cli(sub, _parse_fault) if name == "design" else mod.add_cli(sub)
        else:
            sub.add_parser(name, help=help_, add_help=False)     # listed in the help; never parsed

    p = sub.add_parser("reproduce", help="reproduce a study of the dissertation (report, CSV, figures)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="studies:\n" + "\n".join(f"  {k:<16} {v}" for k, v in STUDY_HELP.items()))
    p.add_argument("name", metavar="NAME", help="the study (list below)")
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=cmd_reproduce)

    args = parser.parse_args(argv)
    if args.command == "case" and args.action != "list" and not args.case:
        parser.error("case show/export need a CASE")
    if args.command == "case" and args.action == "export" and not args.out:
        parser.error("case export needs --out FILE")
    if args.command == "database" and args.action == "build" and not args.case:
        parser.error("database build needs --case CASE")
    if args.command in LONG_COMMANDS:
        _compiled_from_the_start()
    from .sim.powerflow import PowerFlowError

    try:
        if args.command == "eig":
            _output_file("--csv", args.csv)            # before the eigenvalues, not after
        return args.func(args)
    except (ValueError, KeyError, PowerFlowError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
    except OSError as exc:                       # a file that cannot be read or written
        where = exc.filename2 if getattr(exc, "filename2", None) else exc.filename
        msg = f"{where}: {exc.strerror}" if where and exc.strerror else str(exc)
    except MemoryError:
        msg = "out of memory (a shorter run, fewer scenarios or less recording needs less)"
    print(f"dgenv: error: {' '.join(str(msg).split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
