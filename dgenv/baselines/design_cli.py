"""``dgenv design``: GPSO controller design from the command line.

Example (three PSSs, 6 parameters each, one 150 ms fault at bus 4 with the line kept)::

    dgenv design ieee37_3mt --fault line=4-5 --t-clear 0.25 --clear-mode keep \\
        --pss MT1,MT2,MT3 --out design.json --plot convergence.png

Disturbances come from ``--fault`` (repeatable; all share ``--t-fault``, ``--t-clear``,
``--clear-mode``, ``--code``) or from ``--scenarios FILE`` (a JSON list of scenario dicts,
``dgenv.scenarios.Scenario.to_dict``). The design file holds the settings, J, the baseline (the
case's own settings on the same disturbances), the constraint record and the PSO history; apply
it with ``dgenv simulate ... --design design.json``. ``--initial in-force`` starts one particle
of the swarm at the case's own settings of the designed controllers (the result is then never
worse than them); the default draws the whole swarm.
"""

from __future__ import annotations

import json


def _parse_ranges(text: str, what: str) -> dict:
    out = {}
    if not text:
        return out
    for item in text.split(","):
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"{what}: expected NAME=LO:HI[,...], got {item!r}") from None
        if not sep or not sep2:
            raise ValueError(f"{what}: expected NAME=LO:HI[,...], got {item!r}")
    return out


def _parse_values(text: str, what: str) -> dict:
    out = {}
    if not text:
        return out
    for item in text.split(","):
        name, sep, val = item.partition("=")
        try:
            out[name.strip()] = float(val)
        except ValueError:
            raise ValueError(f"{what}: expected NAME=VALUE[,...], got {item!r}") from None
        if not sep:
            raise ValueError(f"{what}: expected NAME=VALUE[,...], got {item!r}")
    return out


def scenarios_from_args(args) -> list:
    """Scenario objects of the ``design`` arguments."""
    from ..scenarios import Disturbance, Scenario

    if args.scenarios:
        with open(args.scenarios) as fh:
            data = json.load(fh)
        if not isinstance(data, list) or not data:
            raise ValueError(f"--scenarios {args.scenarios}: expected a non-empty JSON list of scenarios")
        return [Scenario.from_dict(d) for d in data]
    if not args.fault:
        raise ValueError("give at least one --fault line=A-B (or --scenarios FILE)")
    out = []
    for k, (kind, where) in enumerate(args.fault):
        if kind != "line":
            raise ValueError(f"--fault {kind}={where}: design disturbances are line faults (line=A-B)")
        a, b = where
        kindname = {4: "line_loss", 5: "load_loss"}.get(args.code, "fault")
        d = Disturbance(kindname, args.t_fault, args.t_clear, a=a, b=b if args.code != 5 else None,
                        code=args.code if args.code <= 3 else None, mode=args.clear_mode, r=args.fault_r,
                        x=args.fault_x)
        out.append(Scenario(f"design/{k}", args.case, (d,), load_scale=args.load_scale))
    return out


def cmd_design(args) -> int:
    from .gpso import GPSOProblem, LFPIDesign, PSSDesign, design

    scenarios = scenarios_from_args(args)
    bounds = _parse_ranges(args.bounds, "--bounds")
    fixed = _parse_values(args.fixed, "--fixed")
    designs = []
    pss_names = {"6": ("KS", "T1", "T2", "T3", "T4", "TW"), "3": ("KS", "GAMMA", "SIGMA")}
    for gen in filter(None, (args.pss or "").split(",")):
        free = tuple(n for n in pss_names[args.form] if n not in fixed)
        form = args.form if len(free) == len(pss_names[args.form]) else "custom"
        designs.append(PSSDesign(gen.strip(), form=form, free=free if form == "custom" else (), fixed=fixed,
                                 bounds={k: v for k, v in bounds.items() if k in free}))
    for gen in filter(None, (args.lfpi or "").split(",")):
        designs.append(LFPIDesign(gen.strip(), bounds={k: v for k, v in bounds.items() if k in ("kp", "ki")}))
    if not designs:
        raise ValueError("nothing to design: give --pss GEN[,GEN...] and/or --lfpi GEN[,GEN...]")
    problem = GPSOProblem(scenarios, designs, index=args.index, alpha=args.alpha, beta=args.beta, t_end=args.t_end)
    res = design(problem, variant=args.variant, n_particles=args.particles, max_iter=args.iters,
                 stall_iter=args.stall, seed=args.seed, progress=not args.no_progress,
                 initial=None if args.initial == "random" else args.initial)
    res.save(args.out)
    base = res.baseline.get("J")
    print(f"{problem.case.name}: {len(problem.names)} parameters, {len(scenarios)} disturbance(s); "
          f"J = {res.J if res.J is not None else 'none feasible'} "
          f"(case settings: {base if base is not None else res.baseline.get('violation')}); "
          f"{res.pso['iterations']} iterations, {res.wall_s:.1f} s; wrote {args.out}")
    if args.plot:
        _plot(res, args.plot)
        print(f"wrote {args.plot}")
    return 0 if res.feasible else 3


def _plot(res, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    hist = np.array([np.nan if v is None else v for v in res.pso["history"]], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(np.arange(1, len(hist) + 1), hist, marker="o", ms=3, label="GPSO best J")
    if res.baseline.get("J") is not None:
        ax.axhline(res.baseline["J"], color="k", ls="--", lw=1, label="case's own settings")
    ax.set_xlabel("generation")
    ax.set_ylabel(f"J ({res.index})")
    ax.set_title(f"GPSO on {res.case}")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def add_cli(sub, parse_fault) -> None:
    """Register ``dgenv design`` on the CLI's subparsers (``parse_fault``: the CLI's parser)."""
    from ..metrics import INDICES

    p = sub.add_parser("design", help="design controllers with GPSO (batched nonlinear simulation)")
    p.add_argument("case", help="shipped case name")
    p.add_argument("--fault", action="append", type=parse_fault, help="line=A-B (fault at the A end); repeatable")
    p.add_argument("--scenarios", help="JSON list of scenario dicts instead of --fault")
    p.add_argument("--code", type=int, default=0, help="PST code 0-3 (fault) or 4 (loss of line)")
    p.add_argument("--t-fault", type=float, default=0.1, help="disturbance time, s")
    p.add_argument("--t-clear", type=float, default=0.2, help="clearing time, s")
    p.add_argument("--clear-mode", choices=("trip", "keep"), default="keep",
                   help="at clearing: trip opens the faulted line, keep removes the fault and keeps it")
    p.add_argument("--fault-r", type=float, default=0.0, help="fault resistance, pu on the system base")
    p.add_argument("--fault-x", type=float, default=0.0, help="fault reactance, pu on the system base")
    p.add_argument("--load-scale", type=float, default=1.0, help="operating point: every load scaled")
    p.add_argument("--pss", help="machines whose PSS is designed, comma separated")
    p.add_argument("--form", choices=("6", "3"), default="6",
                   help="6: KS,T1,T2,T3,T4,TW; 3: KS,GAMMA,SIGMA (section 4.3.2)")
    p.add_argument("--lfpi", help="machines whose load-following PI (kp, ki) is designed")
    p.add_argument("--bounds", default="", help="NAME=LO:HI,... overriding the default bounds")
    p.add_argument("--fixed", default="", help="NAME=VALUE,... PSS fields held fixed (e.g. T2=0.05,T4=0.05,TW=5)")
    p.add_argument("--index", choices=sorted(INDICES), default="eq4.1", help="performance index")
    p.add_argument("--alpha", type=float, default=1.0, help="speed weight (eq3.10, eq5.1)")
    p.add_argument("--beta", type=float, default=1.0, help="angle weight (eq3.10, eq5.1)")
    p.add_argument("--t-end", type=float, default=5.0, help="simulated time per particle, s")
    p.add_argument("--variant", choices=("modern", "appendix-d"), default="modern",
                   help="PSO variant: modern (Clerc-Kennedy constriction) or appendix-d (the dissertation's "
                        "Appendix D code)")
    p.add_argument("--particles", type=int, default=50, help="swarm size")
    p.add_argument("--iters", type=int, default=50, help="generations, the initial swarm included")
    p.add_argument("--stall", type=int, default=10, help="stop after this many generations without improvement")
    p.add_argument("--seed", type=int, default=0, help="seed of the swarm")
    p.add_argument("--initial", choices=("random", "in-force"), default="random",
                   help="initial swarm: all random, or one particle at the case's own settings (in-force)")
    p.add_argument("--out", required=True, help="design JSON file to write")
    p.add_argument("--plot", help="convergence PNG to write")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_design)
