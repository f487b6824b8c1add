"""Helpers shared by the speed measurements of :mod:`dgenv.speed`: the machine a record was
measured on (:func:`machine`) and a progress bar over a measurement's stages (:class:`Stages`).
"""

from __future__ import annotations

import os
import platform


def machine() -> dict:
    """The machine a record was measured on: CPU model, cores, numba threads and versions."""
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba

    return {"cpu": cpu, "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(),
            "python": platform.python_version(), "numba": numba.__version__, "platform": platform.platform()}


class Stages:
    """A tqdm bar over the named stages of a benchmark (stderr; ``on=False``: silent).
    :meth:`next` marks the stage now starting."""

    def __init__(self, names, desc: str, on: bool = True):
        from tqdm.auto import tqdm

        self.names = list(names)
        self.bar = tqdm(total=len(self.names), desc=desc, unit="stage", disable=not on)
        self.k = 0

    def next(self, name: str) -> None:
        if self.k:
            self.bar.update(1)
        self.k += 1
        self.bar.set_postfix_str(name)

    def close(self) -> None:
        if self.k:
            self.bar.update(1)
        self.bar.close()
