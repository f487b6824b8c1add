"""Markdown results tables from benchmark summaries: ``python scripts/results_tables.py DIR ...``.

Each DIR is a ``dgenv benchmark --out`` directory (its ``summary.json``). One table per case:
a row per policy, and for every (task, set) pair the secure share, the score IQM and the
probability of improvement over the comparison policy, each with its 95 % interval.
"""

import json
import sys
from pathlib import Path

ORDER = ("no-pss", "fixed-pss", "all-trip", "ieee1547-trip", "time-only", "random", "mas", "oracle")


def _cell(d, fmt):
    return "-" if d is None else f"{d['value']:{fmt}} [{d['lo']:{fmt}}, {d['hi']:{fmt}}]"


def tables(dirs) -> str:
    by_case = {}
    for d in dirs:
        s = json.loads((Path(d) / "summary.json").read_text())
        by_case.setdefault(s["case"], []).append(s)
    out = []
    for case, runs in by_case.items():
        runs.sort(key=lambda s: (s["env"], s["scenarios"]))
        head = ["policy"] + [f"{s['env']} `{s['scenarios']}`: secure / score IQM / P(impr.)" for s in runs]
        names = [p for p in ORDER if any(p in s["policies"] for s in runs)]
        names += sorted({p for s in runs for p in s["policies"]} - set(names))
        out.append(f"`{case}` ({', '.join(str(s['episodes']) for s in runs)} scenarios; P(impr.) over "
                   f"{runs[0]['against']}):\n")
        out.append("| " + " | ".join(head) + " |")
        out.append("| " + " | ".join("---" for _ in head) + " |")
        for p in names:
            cells = [p]
            for s in runs:
                d = s["policies"].get(p)
                cells.append("n/a" if d is None else f"{_cell(d['secure_share'], '.2f')} / "
                             f"{_cell(d['score_iqm'], '.0f')} / {_cell(d['prob_improvement'], '.2f')}")
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(tables(sys.argv[1:]))
