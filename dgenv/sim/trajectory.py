"""Recorded trajectories of a batch: machine angles, speeds, terminal voltages, powers, bus voltages.

Arrays have shape ``(batch, n_times, n_machines)`` (``vphasor``, ``vbus``: ``(batch, n_times,
n_buses)``). Angles are in radians in the network (synchronous) frame; powers (``pe`` real,
``qe`` reactive, both delivered into the network at the machine's terminal; a motor's are
negative) per unit on the system base. ``vphasor`` holds the complex bus voltages, ``vbus`` their magnitudes.
``to_csv`` writes one scenario with the columns ``t``, ``<gen>.delta_deg``, ``<gen>.omega_pu``,
``<gen>.vt_pu``, ``<gen>.pe_pu``, ``<gen>.qe_pu`` and ``bus<N>.v_pu``; the file is written atomically.
"""

from __future__ import annotations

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

    @property
    def vbus(self) -> Optional[np.ndarray]:
        """Bus voltage magnitudes (pu), or None when not recorded."""
        return None if self.vphasor is None else np.abs(self.vphasor)

    @staticmethod
    def concat(chunks):
        if not chunks:
            raise ValueError("no records: the simulator was built with record='none'")
        vb = None if chunks[0].vphasor is None else np.concatenate([c.vphasor for c in chunks], axis=1)
        return Trajectory(chunks[0].system, np.concatenate([c.t for c in chunks]),
                          *(np.concatenate([getattr(c, k) for c in chunks], axis=1)
                            for k in ("delta", "omega", "vt", "pe", "qe")), vphasor=vb)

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
