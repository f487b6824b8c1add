"""From a case to the simulator's arrays: machine slots, parameter rows, initial states, and
the reduced network matrices of each network condition.

Network formulation (current injection, no Newton iteration for linear loads): every
machine is a Norton source ``E''/(ra + j*xd2)`` in parallel with ``1/(ra + j*xd2)``; the
impedance share of the loads, shunts, lines and fault impedances form the admittance matrix
``Y``; an infinite bus (a Slack with no machine) is a known voltage. Buses under a bolted
fault and buses of islands without any source are held at exactly 0 V and removed from the
solve, so neither the unphysical ``V = 0`` root of power-balance formulations nor a singular
matrix can occur (ANDES, which solves in that form, meets both). For the remaining buses ``U``
and the infinite buses ``S``::

    V_U = Z_UU (I_U - Y_US V_S),   Z_UU = inv(Y_UU)

Only the rows and columns at the injection nodes (machine buses, then buses with current or
power loads) are kept: ``V_inj = Zred @ I_inj + Vc``; bus voltages for output use
``V = Zout @ I_inj + Vcout``. An island with machines and no infinite bus is solved the same
way and runs at its own frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout as L
from .blas import one_thread
from .models import REGISTRY, by_family, by_group, module
from .models.loads import load_weights
from .network import Network
from .powerflow import solve_power_flow
from .sequence import fault_shunt, sequence_impedances

_MACHINES = by_group("synchronous")
# machine slots: the synchronous machines first, then the other machine models (fuel cells,
# motors), each in registration order
_SLOT_MODELS = _MACHINES + tuple(m for m in by_family("mach") if m not in _MACHINES)


def _link_targets(model: str, link: str) -> tuple:
    """The models a ``link`` field of ``model`` may name (its declaration's ``Link.target``)."""
    return next(lk.target for lk in REGISTRY[model].links if lk.name == link)


@dataclass(frozen=True)
class Condition:
    """Discrete state of the network: what is switched in, faulted, and how much load."""

    line_on: tuple        # per line, bool
    faults: tuple         # sorted ((bus_i, r, x), ...)
    load_scale: tuple     # per bus multiplier of the nominal load
    gen_on: tuple         # per machine slot, bool


class DynamicSystem:
    """Arrays describing one case for the batched engine (a single scenario's values)."""

    def __init__(self, case):
        self.case = case
        self.net = net = Network(case)
        self._topologies = {}          # line status -> (Ybus, bus component labels), see _topology
        self.pf = solve_power_flow(case, net)
        self.mva = case.mva
        machines = [(m, r) for m in _SLOT_MODELS for r in case.records(m)]
        self.n_sync = sum(m in _MACHINES for m, _ in machines)
        if not self.n_sync:
            raise ValueError(f"{case.name}: no synchronous machine in service: nothing to simulate")
        self.gen_ids = [r["idx"] for _, r in machines]
        self.ng = ng = len(machines)
        self.gen_slot = {idx: g for g, idx in enumerate(self.gen_ids)}
        self.gen_bus = np.array([net.bus_index[r["bus"]] for _, r in machines], dtype=int)
        self.mach = np.zeros((ng, L.N_MACH))
        self.exc = np.zeros((ng, L.N_EXC))
        self.pss = np.zeros((ng, L.N_PSS))
        self.gov = np.zeros((ng, L.N_GOV))
        self.x0 = np.zeros((ng, L.NSTATE))
        self.slot_of = {}                        # (model, idx) -> machine slot
        sn = {}
        self.pe0 = np.zeros(ng)
        self.seq_machine = []                    # (x2, x0, grounded) per slot, system base
        self.motor_shunt = np.zeros(net.nb, dtype=complex)     # admittances the machines leave at their buses
        self.replaced_loads = set()              # PQ loads a machine (a motor) takes over
        for g, (m, rec) in enumerate(machines):
            self.slot_of[(m, rec["idx"])] = g
            init = module(m).init_slot(rec, self)
            self.mach[g] = init.row
            self.x0[g, :len(init.states)] = init.states
            self.pe0[g] = init.pe0
            self.seq_machine.append(init.seq)
            self.motor_shunt[self.gen_bus[g]] += init.shunt
            if init.replaces is not None:
                self.replaced_loads.add(init.replaces)
            if init.vf0 is not None:
                sn[rec["idx"]] = init.sn
                self.exc[g, L.E_VF0] = init.vf0
                self.gov[g, L.G_TM0] = init.tm0
                self.gov[g, L.G_KT] = 1.0
        self.vt0 = np.abs(self.pf.v[self.gen_bus])
        self.sync_slots = np.arange(self.n_sync)
        self._attach_controllers(case, sn)
        self._init_network_data()
        self._reconcile_initial_point()

    def _attach_controllers(self, case, sn):
        exciters = by_group("exciter")
        for m in exciters:
            mod = module(m)
            for rec in case.records(m):
                g = self._slot(rec["syn"])
                self.slot_of[(m, rec["idx"])] = g
                vf0, vt0 = self.exc[g, L.E_VF0], self.vt0[g]
                self.exc[g] = mod.exciter_row(rec)
                self.exc[g, L.E_VF0] = vf0
                # xadifd0 = vf0: the field current of the unsaturated machine at rest
                xe = mod.init_states(self.exc[g], vf0, vt0, vf0, rec["idx"])
                self.x0[g, L.X_EXC:L.X_EXC + len(xe)] = xe
        for m in by_group("pss"):
            for rec in case.records(m):
                _, exc = case.model_of(rec["avr"], exciters)
                g = self._slot(exc["syn"])
                self.slot_of[(m, rec["idx"])] = g
                self.pss[g] = module(m).pss_row(rec)
        for m in by_group("governor"):
            mod = module(m)
            for rec in case.records(m):
                g = self._slot(rec["syn"])
                self.slot_of[(m, rec["idx"])] = g
                tn = rec["Tn"] if rec["Tn"] > 0 else sn[rec["syn"]]
                tm0 = self.gov[g, L.G_TM0]
                self.gov[g] = mod.governor_row(rec, tn / case.mva)
                self.gov[g, L.G_TM0] = tm0
                xg = mod.init_states(self.gov[g], tm0, rec["idx"])
                self.x0[g, L.X_GOV:L.X_GOV + len(xg)] = xg
        driven = {}                              # slot -> the controller driving its prime mover
        for m in by_group("controller"):
            mod = module(m)
            for rec in case.records(m):
                gm, gov = case.model_of(rec["gov"], _link_targets(m, "gov"))
                g = self._slot(gov["syn"])
                if g in driven:
                    raise ValueError(f"{m} {rec['idx']}: {gm} {rec['gov']!r} already has an {driven[g]}")
                driven[g] = m
                self.slot_of[(m, rec["idx"])] = g
                mod.fill_row(self.gov[g], rec)
                k, = mod.SPEC.states
                self.x0[g, L.X_GOV + k] = mod.init_state(self.gov[g], self.pe0[g], rec["idx"])

    def _slot(self, machine_idx):
        for m in _MACHINES:
            if (m, machine_idx) in self.slot_of:
                return self.slot_of[(m, machine_idx)]
        raise KeyError(f"machine {machine_idx!r} is not in service")

    def _init_network_data(self):
        case, net = self.case, self.net
        v0 = np.abs(self.pf.v)
        y_load = self.motor_shunt.copy()
        s_i = np.zeros(net.nb, dtype=complex)
        s_p = np.zeros(net.nb, dtype=complex)
        replaced = self.replaced_loads
        for ld in case.records("PQ"):
            if ld["idx"] in replaced:
                continue
            w = load_weights(ld, case.load_model)
            i = net.bus_index[ld["bus"]]
            p, q = ld["p0"], ld["q0"]
            y_load[i] += (w["p2z"] * p - 1j * w["q2z"] * q) / v0[i] ** 2
            s_i[i] += (w["p2i"] * p + 1j * w["q2i"] * q) / v0[i]
            s_p[i] += w["p2p"] * p + 1j * w["q2q"] * q
        self.y_load = y_load
        self.zip_bus = np.flatnonzero((np.abs(s_i) > 0) | (np.abs(s_p) > 0))
        self.zip_si = s_i[self.zip_bus]
        self.zip_sp = s_p[self.zip_bus]
        self.zip_vmin = case.load_model["vmin"]
        self.nz = len(self.zip_bus)
        self.inj_bus = np.concatenate([self.gen_bus, self.zip_bus]).astype(int)
        machine_buses = {int(b) for b in self.gen_bus}
        self.infinite_bus = np.array(
            [net.bus_index[r["bus"]] for r in case.records("Slack") if net.bus_index[r["bus"]] not in machine_buses],
            dtype=int)

    def _reconcile_initial_point(self):
        """Re-reference ``vref`` and ``pref`` to the dynamic network solution at t = 0.

        The power flow stops at a mismatch of ~1e-11 pu; a fast exciter multiplies the
        resulting terminal-voltage residual by K/TE. Solving the network once with the
        initial states and moving the references by that residual makes dx/dt = 0 to
        round-off instead.
        """
        from .kernels import for_system

        z, vc, zo, vco, gon, zscale = self.reduce(self.initial_condition())
        rec = [np.zeros((1, self.ng)) for _ in range(5)]
        for_system(self).record_point(self.x0, self.mach, self.exc, self.pss, self.gov, z, vc, gon,
                                      self.zip_si, self.zip_sp, zscale, self.zip_vmin, zo, vco, *rec,
                                      np.zeros((1, 0), dtype=np.complex128))
        vt, pe = rec[2][0], rec[3][0]
        has_exc = self.exc[:, L.E_TYPE] != L.EXC_NONE
        self.exc[has_exc, L.E_VREF] += vt[has_exc] - self.vt0[has_exc]
        for (m, _), g in sorted(self.slot_of.items(), key=lambda item: item[1]):
            reconcile = getattr(module(m), "reconcile", None)
            if reconcile is not None:
                reconcile(self, g, vt[g], pe[g])
        self.vt0 = vt
        self.pe0 = pe

    # ---- network conditions ----
    def initial_condition(self) -> Condition:
        return Condition(line_on=tuple(bool(b) for b in self.net.line_in_service), faults=(),
                         load_scale=(1.0,) * self.net.nb, gen_on=(True,) * self.ng)

    def apply(self, cond: Condition, action) -> Condition:
        """The condition after one event action (see ``events.py``); errors name the bad id."""
        kind = action[0]
        net = self.net
        if kind in ("fault_on", "fault_off"):
            if action[1] not in net.bus_index:
                raise ValueError(f"fault: bus {action[1]!r} is not in case {self.case.name}")
            i = net.bus_index[action[1]]
            rest = tuple(f for f in cond.faults if f[0] != i)
            if kind == "fault_on":
                code = action[4]
                if i in set(self.infinite_bus.tolist()):
                    raise ValueError(f"fault: bus {action[1]!r} is the infinite bus; a fault there is not defined")
                r, x = float(action[2]), float(action[3])
                if code != 0:
                    z2, z0 = sequence_impedances(self, cond, i)
                    zd = fault_shunt(code, z2, z0, complex(r, x))
                    r, x = (zd.real, zd.imag) if np.isfinite(zd) else (np.inf, np.inf)
                rest = tuple(sorted(rest + ((i, r, x),)))
            return Condition(cond.line_on, rest, cond.load_scale, cond.gen_on)
        if kind == "line":
            if action[1] not in net.line_index:
                raise ValueError(f"line switch: line {action[1]!r} is not in case {self.case.name}")
            on = list(cond.line_on)
            on[net.line_index[action[1]]] = bool(action[2])
            return Condition(tuple(on), cond.faults, cond.load_scale, cond.gen_on)
        if kind == "load":
            scale = list(cond.load_scale)
            if action[1] is None:
                scale = [action[2]] * net.nb
            else:
                if action[1] not in net.bus_index:
                    raise ValueError(f"load step: bus {action[1]!r} is not in case {self.case.name}")
                scale[net.bus_index[action[1]]] = action[2]
            return Condition(cond.line_on, cond.faults, tuple(scale), cond.gen_on)
        if kind == "gen":
            if action[1] not in self.gen_slot:
                raise ValueError(f"generator switch: machine {action[1]!r} is not in case {self.case.name}")
            on = list(cond.gen_on)
            on[self.gen_slot[action[1]]] = bool(action[2])
            return Condition(cond.line_on, cond.faults, cond.load_scale, tuple(on))
        raise ValueError(f"unknown event action {kind!r}")

    _TOPOLOGY_CACHE = 256      # topologies kept by _topology (a study uses a handful)

    def _topology(self, line_on: tuple):
        """``(Ybus of the lines, component label of each bus)`` for a line status, memoised:
        conditions that differ only in faults, loads or machine connection share them."""
        cache = self._topologies
        hit = cache.get(line_on)
        if hit is None:
            if len(cache) >= self._TOPOLOGY_CACHE:
                cache.clear()
            on = np.array(line_on, dtype=bool)
            hit = (self.net.ybus(on), self.net.components(on))
            for arr in hit:
                arr.flags.writeable = False
            cache[line_on] = hit
        return hit

    def islands(self, line_on: tuple) -> np.ndarray:
        """Connected-component label (a bus index) of every bus for the line status ``line_on``
        (a condition's ``line_on``), memoised with the topology; do not modify the array."""
        return self._topology(line_on)[1]

    @one_thread
    def reduce(self, cond: Condition):
        """``(Zred, Vc, Zout, Vcout, gen_on, zip_scale)`` of a condition."""
        net = self.net
        gen_on = np.array(cond.gen_on, dtype=bool)
        scale = np.array(cond.load_scale)
        y_lines, labels = self._topology(cond.line_on)
        y = y_lines.copy()
        y[np.diag_indices(net.nb)] += self.y_load * scale
        y_norton = self.mach[:, L.M_YNR] + 1j * self.mach[:, L.M_YNI]     # as the kernel uses it
        np.add.at(y, (self.gen_bus[gen_on], self.gen_bus[gen_on]), y_norton[gen_on])
        zero = np.zeros(net.nb, dtype=bool)
        for i, r, x in cond.faults:
            if r == 0.0 and x == 0.0:
                zero[i] = True
            elif np.isfinite(r) and np.isfinite(x):
                y[i, i] += 1.0 / complex(r, x)
        live = np.zeros(net.nb, dtype=bool)          # labels are bus indices
        live[labels[self.infinite_bus]] = True
        live[labels[self.gen_bus[gen_on]]] = True
        zero |= ~live[labels]
        known = np.zeros(net.nb, dtype=bool)
        known[self.infinite_bus] = True
        known &= ~zero
        unk = np.flatnonzero(~zero & ~known)
        kn = np.flatnonzero(known)
        zfull = np.zeros((net.nb, net.nb), dtype=complex)
        vfull = np.zeros(net.nb, dtype=complex)
        if unk.size:
            zuu = np.linalg.inv(y[np.ix_(unk, unk)])
            zfull[np.ix_(unk, unk)] = zuu
            if kn.size:
                vinf = self.pf.v[kn]
                vfull[unk] = -zuu @ (y[np.ix_(unk, kn)] @ vinf)
        vfull[kn] = self.pf.v[kn]
        inj = self.inj_bus
        zip_scale = scale[self.zip_bus] * (~zero[self.zip_bus])
        # C order throughout, as the Simulator's pool stores them: one compiled signature for both
        return (np.ascontiguousarray(zfull[np.ix_(inj, inj)]), vfull[inj], np.ascontiguousarray(zfull[:, inj]), vfull,
                gen_on.astype(np.float64), zip_scale)
