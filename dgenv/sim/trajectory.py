"""Recorded trajectories of a batch: machine angles, speeds, terminal voltages, powers, bus voltages.

Arrays have shape ``(batch, n_times, n_machines)`` (``vphasor``, ``vbus``: ``(batch, n_times,
n_buses)``). Angles are in radians in the network (synchronous) frame; powers (``pe`` real,
``qe`` reactive, both delivered into the network at the machine's terminal; a motor's are
negative) per unit on the system base. ``vphasor`` holds the complex bus voltages, ``vbus`` their magnitudes.
``to_csv`` writes one scenario with the columns ``t``, ``<gen>.delta_deg``, ``<gen>.omega_pu``,
``<gen>.vt_pu``, ``<gen>.pe_pu``, ``<gen>.qe_pu`` and ``bus<N>.v_pu``; the file is written atomically.
"""

from __future__ import annotations

import math
import mmap
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..atomic import atomic_open


@dataclass
class Trajectory:
    system: object
    t: np.ndarray
    delta: np.ndarray
    omega: np.ndarray
    vt: np.ndarray
    pe: np.ndarray
    qe: np.ndarray
    vphasor: Optional[np.ndarray] = None

    @classmethod
    def of(cls, system, t: np.ndarray, arrays, with_phasors: bool) -> "Trajectory":
        """From :func:`record_arrays`-shaped ``arrays``; the phasors only ``with_phasors``."""
        rd, ro, rv, rp, rq, rb = arrays
        return cls(system, t, rd, ro, rv, rp, rq, rb if with_phasors else None)

    @property
    def vbus(self) -> Optional[np.ndarray]:
        """Bus voltage magnitudes (pu), or None when not recorded."""
        return None if self.vphasor is None else np.abs(self.vphasor)

    @property
    def gen_ids(self):
        return self.system.gen_ids

    @property
    def bus_ids(self):
        return self.system.net.bus_ids

    def gen(self, gen_id) -> int:
        try:
            return self.system.gen_ids.index(gen_id)
        except ValueError:
            raise KeyError(f"no machine {gen_id!r}; machines: {self.system.gen_ids}") from None

    def bus_v(self, bus, scenario: int = 0) -> np.ndarray:
        if self.vphasor is None:
            raise ValueError("bus voltages were not recorded (record='gens')")
        return np.abs(self.vphasor[scenario, :, self.system.net.bus_index[bus]])

    def line_flow(self, line, scenario: int = 0) -> np.ndarray:
        """Complex power (pu, system base) entering line ``line`` at its ``bus1`` end.

        Uses the pi-model stamps and the recorded voltages; valid while the line is closed.
        """
        if self.vphasor is None:
            raise ValueError("bus voltages were not recorded (record='gens')")
        net = self.system.net
        k = net.line_index[line]
        v1 = self.vphasor[scenario, :, net.line_from[k]]
        v2 = self.vphasor[scenario, :, net.line_to[k]]
        return v1 * np.conj(net.y11[k] * v1 + net.y12[k] * v2)

    def columns(self, scenario: int = 0) -> dict:
        """Named columns of one scenario (the CSV layout)."""
        cols = {"t": self.t}
        for g, gid in enumerate(self.gen_ids):
            cols[f"{gid}.delta_deg"] = np.degrees(self.delta[scenario, :, g])
            cols[f"{gid}.omega_pu"] = self.omega[scenario, :, g]
            cols[f"{gid}.vt_pu"] = self.vt[scenario, :, g]
            cols[f"{gid}.pe_pu"] = self.pe[scenario, :, g]
            cols[f"{gid}.qe_pu"] = self.qe[scenario, :, g]
        if self.vphasor is not None:
            vb = self.vbus
            for i, bid in enumerate(self.bus_ids):
                cols[f"bus{bid}.v_pu"] = vb[scenario, :, i]
        return cols

    def to_csv(self, path, scenario: int = 0) -> None:
        cols = self.columns(scenario)
        data = np.column_stack(list(cols.values()))
        with atomic_open(path) as fh:
            np.savetxt(fh, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


_MAPPED_BYTES = 1 << 22


def record_arrays(batch: int, rows: int, ng: int, n_buses: int) -> tuple:
    """Uninitialised ``(delta, omega, vt, pe, qe, vphasor)`` arrays of ``rows`` records: five
    ``(batch, rows, ng)`` float arrays and ``(batch, rows, n_buses)`` complex phasors."""
    big = batch * rows * max(8 * ng, 16 * n_buses) >= _MAPPED_BYTES
    new = _record_array if big else np.empty           # small ones (every environment step) plainly
    return tuple(new((batch, rows, ng), np.float64) for _ in range(5)) + \
        (new((batch, rows, n_buses), np.complex128),)


def _record_array(shape: tuple, dtype) -> np.ndarray:
    """An uninitialised record array; from 4 MiB on, in an anonymous memory map of its own.

    NumPy asks the kernel for transparent huge pages for arrays of 4 MiB and more
    (``madvise``); where the kernel then compacts memory to find them at the page fault (THP
    ``defrag`` = ``madvise``, a common default), a fresh 123 MB record of 1,024 scenarios took
    16-30 % longer to write on the development machine (2026-12-21, ``ieee37_3mt`` without prime
    movers, 5 s, two threads, alternating). Records are written once, in order, so huge pages
    give them nothing; a plain map takes ordinary pages and is returned to the system when the
    array goes."""
    nbytes = math.prod(shape) * np.dtype(dtype).itemsize
    if nbytes < _MAPPED_BYTES:
        return np.empty(shape, dtype=dtype)
    return np.frombuffer(mmap.mmap(-1, nbytes), dtype=dtype).reshape(shape)


class RecordLog:
    """The records a Simulator keeps since t = 0, in arrays with room to grow.

    A call that keeps its records writes them in place after the rows already kept
    (:meth:`room`, then :meth:`commit`), so a run's records are written once and never copied: a
    copy of the kept rows into a fresh array of the whole length cost a quarter to a third of a
    1,024-scenario run on two threads (the copy is serial, and the fresh pages are faulted in by
    one thread). Room doubles when it runs out, so many short calls copy each row a bounded
    number of times. :meth:`trajectory` gives views of the kept rows.
    """

    def __init__(self, system, batch: int, n_buses: int):
        """Empty; ``n_buses`` columns of bus phasors (0 when only the machines are recorded, and
        then trajectories carry none)."""
        self.system, self.batch, self.n_buses = system, batch, n_buses
        self.rows = 0
        self._alloc(0)

    def _alloc(self, cap: int) -> None:
        self.t = np.empty(cap)
        self.arrays = record_arrays(self.batch, cap, self.system.ng, self.n_buses)

    def room(self, n: int) -> tuple:
        """The six record arrays (``delta, omega, vt, pe, qe, vphasor``; their row axis 1) with room
        for ``n`` rows after the :attr:`rows` kept; the kept rows are moved when room grows."""
        cap = self.t.shape[0]
        if self.rows + n > cap:
            old_t, old = self.t, self.arrays
            self._alloc(max(self.rows + n, 2 * cap))
            k = self.rows
            self.t[:k] = old_t[:k]
            for new, prev in zip(self.arrays, old):
                new[:, :k] = prev[:, :k]
        return self.arrays

    def commit(self, times: np.ndarray) -> "Trajectory":
        """Count the ``len(times)`` rows written after the kept ones as kept; their Trajectory (views)."""
        k, n = self.rows, len(times)
        self.t[k:k + n] = times
        self.rows = k + n
        return self._views(k, k + n)

    def trajectory(self) -> "Trajectory":
        """Every kept row (views)."""
        if self.rows == 0:
            raise ValueError("no records: the simulator was built with record='none'")
        return self._views(0, self.rows)

    def _views(self, a: int, b: int) -> "Trajectory":
        return Trajectory.of(self.system, self.t[a:b], [x[:, a:b] for x in self.arrays], self.n_buses > 0)
