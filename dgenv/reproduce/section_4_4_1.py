"""Section 4.4.1 with the reference multi-agent system: the IEEE 37-node feeder with two
microturbines, "no suitable controller in the database" and "classified and adapted".

Case ``ieee37_2mt`` (MT1, 160 kW class, at bus 13; MT2, 240 kW class, at bus 36; one local
control agent each), the frozen set ``section-4.4.1`` (bolted three-phase faults at bus 30
(line 30-31, "far from DGs"), bus 1 (line 1-2, "close to the main substation") and bus 10
(line 10-11, "close to DGs"), on at 0.1 s; the printed clearings 100, 50 and 50 ms (0.1-0.2,
0.1-0.15, 0.1-0.15 s) and the others of 50, 100, 150, 200 ms; both clearing modes; every MT with
and without a stored controller: docs/scenarios.md). The reference MAS runs with the shipped
classifiers and controller database of the case (``dgenv/data/*ieee37_2mt*``); for a "missing"
scenario the global agent designs after the episode (GPSO, a small swarm) and the disturbance
is run again, as in ``dgenv reproduce section-4.4.2``. The environment's defaults apply (the
microturbines are distributed resources on a feeder: IEEE 1547 frequency trip on).
"""

from __future__ import annotations

import os

from .common import md_table
from .mas_sections import (
    CLASSIFIED_AND_ADAPTED,
    SWARM,
    adaptation_measures,
    ccts,
    claim,
    claims_table,
    misses,
    pipeline_checks,
    plot_j_vs_clearing,
    plot_speeds,
    result_table,
    run_mas_set,
    scenario_key,
    share,
    split_results,
    stable,
    stored_vs_fixed,
    write_agent_csv,
    write_outputs,
)

CASE = "ieee37_2mt"
SET = "section-4.4.1"
PRINTED = {"30-31": 100, "1-2": 50, "10-11": 50}        # ms: Figs. 4.26-4.28
WHERE = {"30-31": "near bus 30, far from the DGs", "1-2": "near bus 1, close to the substation",
         "10-11": "near bus 10, close to the DGs"}


def run(out_dir: str, arch: str = "modern", swarm: dict = None, limit: int = None, data_dir=None) -> dict:
    """The study; ``limit``: only the first ``limit`` scenarios of the set (smoke tests);
    ``data_dir``: classifiers and database from there instead of ``dgenv/data``."""
    os.makedirs(out_dir, exist_ok=True)
    agents = ["MT1", "MT2"]
    results = run_mas_set(SET, CASE, arch=arch, swarm=swarm, limit=limit, data_dir=data_dir,
                          traces=lambda s: dict(s.meta).get("paper"))
    claims = _claims(results, agents)
    checks = pipeline_checks(results, claims)
    write_agent_csv(os.path.join(out_dir, "agents.csv"), results, agents)
    figs = []
    for mode in ("keep", "trip"):
        if plot_speeds(os.path.join(out_dir, f"speeds_{mode}.png"),
                       [r for r in results if r["paper"] and r["mode"] == mode], agents,
                       f"Section 4.4.1, the printed faults (Figs. 4.26-4.28), line {mode}"):
            figs.append(f"speeds_{mode}.png")
    if plot_j_vs_clearing(os.path.join(out_dir, "j_lca.png"), results, agents,
                          "Section 4.4.1: J_LCA against clearing"):
        figs.append("j_lca.png")
    return write_outputs(out_dir, _report(results, agents, claims, figs, arch), results, claims, checks,
                         {"case": CASE, "set": SET, "arch": arch, "swarm": dict(SWARM, **(swarm or {}))})




def _claims(results, agents) -> list:
    paper, missing, found, miss_paper, found_paper = split_results(results)
    out = []

    les_paper = [r["les"] for r in miss_paper]
    les_any = [r for r in missing if r["les"]]
    rode = [r for r in miss_paper if stable(r) and not r["les"]]
    out.append(claim(
        "No suitable controller in the database for both microturbines: the local agents disconnect the "
        "microturbines and send a LES to the global agent", "4.4.1 C",
        all(n == len(agents) for n in les_paper) if miss_paper else None,
        f"both LES in {share(n == len(agents) for n in les_paper)} printed scenarios, some LES in "
        f"{share(n > 0 for n in les_paper)}; over the whole set {len(les_any)} of {len(missing)} missing scenarios "
        f"({', '.join(scenario_key(r) for r in les_any) or 'none'})",
        "" if all(n == len(agents) for n in les_paper) or not miss_paper else
        (f"with this suite's standard models the MTs ride through {share(stable(r) for r in miss_paper)} of these "
         "faults with the case's own PSS (critical clearing times: "
         f"{ccts(miss_paper)}), so no violation persists for the agents' 1 s and nothing is disconnected; "
         "the agents report the disturbance as classified without a stored controller, which is what "
         "triggers the global agent here (docs/agents.md)" if rode else "")
        + ("; the other episodes, with the line opened, island MTs with more load than they carry and are ended "
           "by the 1547 frequency trip ("
           + ", ".join(f"{scenario_key(r)} at {r['t_end']:.2f} s" for r in miss_paper if not stable(r) and not r["les"])
           + ") before the 1 s persistence test" if any(not stable(r) and not r["les"] for r in miss_paper)
           else "")))

    designed = [r for r in missing if (r.get("learned") or "").startswith("designed")]
    out.append(claim(
        "The global agent generates or designs controllers for this specific disturbance", "4.4.1 C",
        all((r.get("learned") or "").startswith("designed") for r in miss_paper) if miss_paper else None,
        f"designed in {share((r.get('learned') or '').startswith('designed') for r in miss_paper)} printed and "
        f"{len(designed)} of {len(missing)} missing scenarios of the set",
        "" if all((r.get("learned") or "").startswith("designed") for r in miss_paper) or not miss_paper else
        "where GPSO found no feasible setting, no PSS keeps the MTs inside the guided constraints: the line "
        "opened on the trunk islands the MTs with more load than they carry"))

    out.append(claim("... and updates the local agents' neural networks", "4.4.1 C", None,
                     "not run in this study: the mechanism exists (agents_reference/retraining.py, "
                     "MASPolicy(trainer=...); docs/agents.md: a fault the networks missed is named by all three "
                     "after one retraining), but a retraining costs about a minute per network",
                     "the study runs with the shipped networks, trained once before it"))

    applied, measured = adaptation_measures(found_paper, agents)
    ok = [stable(r) and not r["les"] for r in found_paper if r["mode"] == "keep"]
    out.append(claim(
        CLASSIFIED_AND_ADAPTED, "4.4.1 C", (all(applied) and all(ok)) if found_paper else None,
        measured + f"; line kept: stable without LES in {share(ok)}",
        "" if (all(applied) and all(ok)) or not found_paper else
        "classification misses on these scenarios: " + misses(found_paper, agents) + "; an agent that names no "
        "line keeps its controller, one that names a wrong line applies that line's setting"))

    for mode, label in (("keep", "the line kept"), ("trip", "the line opened (PST's clearing)")):
        st = [stable(r) or stable(r.get("after")) for r in paper if r["mode"] == mode]
        st_first = [stable(r) for r in paper if r["mode"] == mode]
        lost = [r for r in paper if r["mode"] == mode and not stable(r)]
        out.append(claim(
            f"In all three simulated scenarios system stability is achieved using the proposed algorithm ({label})",
            "4.4.1 C", all(st_first) if st_first else None,
            f"stable in {share(st_first)} printed episodes (both database cases), after learning "
            f"{share(st)}",
            "" if all(st_first) or not st_first else
            "opening line 1-2 islands the whole feeder (380 kW of MTs against 814 kW of load) and opening 10-11 "
            "islands MT1 (bus 13) with the loads beyond bus 10: the island's frequency leaves the 1547 band "
            f"whatever the controller (lost: {', '.join(scenario_key(r) + ' ' + r['database'] for r in lost)})"
            if mode == "trip" else
            f"lost: {', '.join(scenario_key(r) + ' ' + r['database'] + ' (' + r['verdict'] + ')' for r in lost)}"))

    eps = [(r, a) for r in results for a in agents if r["agents"][a]["recorded"]]
    right_all = [r["agents"][a]["named_right"] for r, a in eps]
    out.append(claim(
        "The trained network has been tested and has proven the ability to classify all possible faults and "
        "map them with the proper setting", "4.4.1 B", all(right_all) if eps else None,
        f"in the episodes: line named right in {share(right_all)} agent-episodes that recorded a window "
        "(per agent: " + ", ".join(a + " " + share(r["agents"][a]["named_right"] for r in results
                                                   if r["agents"][a]["recorded"]) for a in agents) + ")",
        "" if all(right_all) or not eps else
        "misses: " + misses(results, agents) + "; held-out accuracy of the shipped nets: docs/classifier.md"))

    pairs, lower, learned, gain = stored_vs_fixed(missing, found)
    out.append(claim(
        "Controllers tuned at one operating condition may be ineffective or harmful after a large disturbance; "
        "with the MAS (the setting adapted to the disturbance) that is no longer a problem", "4.4.1 (intro)",
        (all(lower) and all(learned)) if pairs else None,
        f"stored setting vs the case's fixed PSS: J_LCA lower in {share(lower)} stable pairs" + gain
        + f"; after the global agent learned it, lower in {share(learned)}",
        "" if (all(lower) and all(learned)) or not pairs else _why_not_lower(pairs)))

    # Section 4.5's summary of Table 4.9, checked on this feeder's faults
    mono, closer = [], []
    for line in dict.fromkeys(r["line"] for r in found):
        rs = sorted((r for r in found if r["line"] == line and r["mode"] == "keep" and stable(r)),
                    key=lambda r: r["duration_ms"])
        if len(rs) >= 2:
            mono.append(all(a["j_sum"] < b["j_sum"] for a, b in zip(rs, rs[1:])))
    for ms in sorted({r["duration_ms"] for r in found}):
        j = {r["line"]: r["j_sum"] for r in found if r["mode"] == "keep" and r["duration_ms"] == ms and stable(r)}
        if "30-31" in j and "10-11" in j:
            closer.append(j["10-11"] > j["30-31"])
    out.append(claim(
        "J_LCA grows with the clearing time and as the fault is closer to the microturbines", "4.5 (Table 4.9), "
        "checked here", (all(mono) and all(closer)) if mono or closer else None,
        f"line kept, stored controllers: J rises with clearing on {share(mono)} lines; fault near bus 10 "
        f"(close to the DGs) costs more than near bus 30 (far) at {share(closer)} clearing times",
        "" if all(mono) and all(closer) else "see `j_lca.png`"))
    return out


def _tail_table(results, agents) -> str:
    from dgenv.agents_reference import shipped_database

    db = shipped_database(CASE)
    rows = []
    for r in results:
        if r["database"] != "found" or r["mode"] != "keep" or not r["paper"]:
            continue
        m = next((x for x in results if x["database"] == "missing" and scenario_key(x) == scenario_key(r)), None)
        a, b = (int(v) for v in r["line"].split("-"))
        hit = {g: db.lookup(g, (a, b), 0) for g in agents}
        fmt = lambda v: "-" if v is None else f"{v:.2g}"  # noqa: E731
        rows.append([scenario_key(r), " / ".join("-" if hit[g] is None else f"{hit[g][0]['KS']:.1f}" for g in agents),
                     " / ".join(fmt(r["agents"][g]["tail_dev"]) for g in agents),
                     " / ".join(fmt(m["agents"][g]["tail_dev"]) for g in agents) if m else "-"])
    return md_table(["scenario", f"stored Ks ({' / '.join(agents)})", "stored settings", "case's PSS (missing)"],
                    rows) if rows else "(not run)"


def _why_not_lower(pairs) -> str:
    """Why a stored or learned setting did not lower J: the database's settings are designed for
    another fault (150 ms, line kept) and must pass the 5 % damping check, the global agent may
    have kept the settings in force."""
    from dgenv.agents_reference import shipped_database

    db = shipped_database(CASE)
    incumbent = sorted(k.split("/")[0] for k, e in db.entries.items()
                       if e.get("provenance", {}).get("method") == "incumbent")
    not_lower = sorted({f["line"] for f, m in pairs if f["j_sum"] > m["j_sum"]})
    kept = [scenario_key(m) for _, m in pairs if str(m.get("learned") or "").startswith("kept")]
    lower = sorted({f["line"] for f, _ in pairs} - set(not_lower))
    text = (f"the stored setting is worse on lines {', '.join(not_lower) or 'none'}: the database's settings "
            "are GPSO designs for a 150 ms fault with the line kept that had to beat the case's own PSS there and "
            "pass a 5 % damping check at the operating point (docs/gpso.md); at other clearing times they need "
            "not be better")
    if incumbent:
        text += f"; {len(incumbent)} of {len(db)} classes keep the case's own PSS ({', '.join(incumbent)})"
    if kept:
        text += f"; the global agent kept the settings in force for {', '.join(kept)}"
    if lower:
        text += f"; on lines {', '.join(lower)} the stored settings lower J in every stable pair"
    return text




def _report(results, agents, claims, figs, arch) -> str:
    from ..scenarios import system_for

    system = system_for(CASE)
    kw = {g: system.pe0[k] * system.mva * 1000 for k, g in enumerate(system.gen_ids)}
    load = sum(r["p0"] for r in system.case.records("PQ")) * system.mva * 1000
    mt = sum(kw.values())
    setup = md_table(["", "dissertation (4.4.1)", "here"], [
        ["microturbines", "160 kW at bus 13, 240 kW at bus 36",
         f"MT1 at bus 13, MT2 at bus 36 (behind step-up transformers), dispatch {kw['MT1']:.0f} / {kw['MT2']:.0f} kW"],
        ["load, MT share", "819 kW, about 49 %", f"{load:.0f} kW (Table 4.4), MTs {100 * mt / load:.1f} %"],
        ["faults", "three-phase to ground near bus 30 (0.1-0.2 s), bus 1 (0.1-0.15 s), bus 10 (0.1-0.15 s)",
         "bolted at bus 30 (line 30-31), bus 1 (1-2), bus 10 (10-11); the printed clearings (*) and 50-200 ms; "
         "line kept or opened"],
        ["controller", "PSS (Ks, gamma, sigma), Table 4.6 bounds Ks 0-400, gamma 0.1-10, sigma 1-12",
         "IEEEST in the same 3-parameter form; Ks 0-20 (docs/gpso.md), gamma and sigma as printed"],
        ["GPSO (Table 4.6)", "50 particles, 50 iterations, 10 unchanged",
         f"database: 20 particles, 10 generations, stall 4 (150 ms faults, every line); global agent: "
         f"{SWARM['n_particles']} particles, {SWARM['max_iter']} generations"],
        ["guided constraints", "speed deviation (Fig. 4.25), rotor angle +-200 deg",
         "speed +-0.05 pu for 1 s narrowing to +-0.01 pu at 3 s, angle +-200 deg, terminal-voltage envelope, "
         "real power"],
        ["index", "eq. 4.5 (lost in the text)",
         "GPSO: eq. 4.1 (speed deviations); reported: J_LCA, eq. 4.7 (pu^2 s, while connected)"],
        ["neural network", "Table 4.7 (22 outputs, bus-36 voltage)",
         f"`{arch}` net per MT on its own terminal voltage, the 22 classes of Appendix E; `table-4.7` also shipped"],
    ])
    fig_text = "\n".join(f"![{f}]({f})" for f in figs)
    tail = _tail_table(results, agents)
    return f"""# Section 4.4.1 with the reference multi-agent system (IEEE 37-node feeder, two microturbines)

Command: `dgenv reproduce section-4.4.1 --out DIR`. Case `ieee37_2mt`, scenario set
`section-4.4.1` (docs/scenarios.md); reference MAS (docs/agents.md) with the shipped classifiers
(`{arch}`) and controller database (`dgenv/data/*ieee37_2mt*`). For the "missing" scenarios
neither MT finds a stored controller (each keeps the case's own PSS); the global agent designs
after the episode (GPSO, {SWARM['n_particles']} particles, up to {SWARM['max_iter']} generations) and
the same disturbance is run again with its design readable ("after learning"). Files:
`agents.csv` (per scenario, run and agent: J_LCA, LES, the line named, ...), `summary.json`,
{', '.join(f'`{f}`' for f in figs)}.

## Setup: the dissertation's and ours

{setup}

## Results

J_LCA per MT (pu^2 s, counted while connected), LES per MT, the line each local agent's
classifier named 50 ms after the onset, and the episode's verdict. `*`: the dissertation's
clearing time (Figs. 4.26-4.28 give responses, no numbers).

{result_table(results, agents)}

## The dissertation's findings, checked

{claims_table(claims)}

## Differences, explained

- **Which clearing mode.** The dissertation reports every scenario stable. With the line opened
  (PST's clearing) a fault on line 1-2 islands the whole feeder (the MTs carry less than half its
  load) and no controller can save it; with the line kept the MTs ride through. The "line kept"
  reading matches the dissertation better, as in sections 4.4.2 and 4.5.
- **Why no LES where the dissertation has them.** Section 4.4.1 has the local agents disconnect
  and signal the global agent when no controller is stored. With the suite's standard models the
  MTs ride through the printed faults with the line kept even with the case's own PSS (critical clearing times
  {ccts([r for r in results if r['paper']])}), so a missing controller costs J_LCA but no
  violation persists for the agents' 1 s; the global agent is triggered by the agents' report
  "classified, no stored controller" (docs/agents.md), designs, and J falls.
- **Sustained oscillation with some stored settings.** The database's GPSO scores a design by
  eq. 4.1 over 5 s and its guided speed envelope allows +-0.01 pu from 3 s on, so it accepts
  stabiliser gains that leave a small undamped oscillation (the ~7.7 Hz exciter-PSS mode that
  gains above ~10 destabilise: docs/gpso.md, docs/environments.md). Largest speed deviation in the
  episode's last second (pu), with the stored settings against the case's own PSS, line kept:

{tail}

- **The numbers.** The dissertation gives responses (Figs. 4.26-4.28), no indices; the J_LCA here
  are eq. 4.7 over a 5 s episode. The database's designs are for 150 ms faults at each line's
  first bus with the line kept, the global agent's for the scenario's own clearing.

{fig_text}
"""
