"""The README's speed figures from one or more runs of ``scripts/speed_all.sh``: for each figure
the median over the runs and its range, as a markdown list (stdout) and JSON (``--json FILE``).

Usage: python scripts/speed_summary.py RUN_DIR [RUN_DIR ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path


def _figures(run: Path) -> dict:
    """The figures of one run directory, name -> value."""
    def load(name):
        return json.loads((run / f"{name}.json").read_text())

    sim, env, gpso, train, cold = (load(n) for n in ("simulator", "env", "gpso", "train", "cold_start"))
    out = {"ratio_single": sim["ratio_single"], "ratio_batched": sim["ratio_batched"],
           "andes_default_wall_s": sim["andes"]["default"]["wall_s"], "dgenv_single_wall_s": sim["dgenv"]["wall_s"]}
    for b, v in sim["dgenv"]["throughput_scenario_s_per_s"].items():
        out[f"throughput_B{b}"] = v
    for b, v in sim["dgenv"].get("throughput_one_thread_scenario_s_per_s", {}).items():
        out[f"throughput_B{b}_one_thread"] = v
    if "thread_gain" in sim["dgenv"]:
        out["thread_gain"] = sim["dgenv"]["thread_gain"]
    for case, v in sim["cases"].items():
        out[f"{case}_ms_per_sim_s"] = 1e3 * v["wall_s_per_sim_s"]
    for case, v in env["single"].items():
        out[f"env_single_{case}"] = v["steps_per_s"]
    for case, v in env["batched"].items():
        out[f"env_N64_{case}"] = v["env_steps_per_s"]
    for case, v in env["batched_threads"].items():
        out[f"env_N64_both_cores_{case}"] = v["env_steps_per_s"]
        out[f"env_N64_gain_{case}"] = v["speedup_wall"]
    out.update({"gpso_design_s": gpso["design_wall_s"], "gpso_speedup": gpso["speedup_batched"],
                "train_native_steps_per_s": train["native_agent_steps_per_s"],
                "train_sb3_steps_per_s": train["sb3_agent_steps_per_s"], "train_ratio": train["ratio_native_vs_sb3"]})
    for what in ("env", "simulate"):
        rec = cold[what]
        for tier in ("cold", "warm", "cold_compiling_here"):
            key = "first_step_s" if what == "env" else "wall_s"
            out[f"{what}_{tier}_s"] = rec[tier][key]
        out[f"{what}_background_compile_s"] = rec["background_compile_s"]
    return out


def summarise(runs: list) -> dict:
    """Figure -> ``{"median", "min", "max", "runs"}`` over the run directories ``runs``."""
    per_run = [_figures(Path(r)) for r in runs]
    names = [k for k in per_run[0] if all(k in f for f in per_run)]
    return {k: {"median": statistics.median(f[k] for f in per_run), "min": min(f[k] for f in per_run),
                "max": max(f[k] for f in per_run), "runs": len(per_run)} for k in names}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="directories written by scripts/speed_all.sh")
    p.add_argument("--json", help="also write the summary as JSON to this file")
    args = p.parse_args(argv)
    res = summarise(args.runs)
    for k, v in res.items():
        print(f"- {k}: {v['median']:.4g} (range {v['min']:.4g}-{v['max']:.4g}, {v['runs']} runs)")
    if args.json:
        tmp = f"{args.json}.tmp"
        with open(tmp, "w") as f:
            json.dump({"schema": 1, "figures": res, "runs": [str(r) for r in args.runs]}, f, indent=1)
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
