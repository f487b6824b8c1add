"""Small helpers shared by the reproductions: atomic writes of CSV, JSON and markdown."""

from __future__ import annotations

import json

import numpy as np

from ..atomic import atomic_open


def _atomic_write(path, write) -> None:
    with atomic_open(path) as fh:
        write(fh)


def write_csv(path, columns: dict) -> None:
    names = list(columns)
    data = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    _atomic_write(path, lambda fh: np.savetxt(fh, data, delimiter=",", header=",".join(names),
                                              comments="", fmt="%.8g"))


def write_json(path, obj) -> None:
    _atomic_write(path, lambda fh: json.dump(obj, fh, indent=2, default=float))


def write_text(path, text: str) -> None:
    _atomic_write(path, lambda fh: fh.write(text))


def md_table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)
