"""Performance indices and stability verdicts of simulated trajectories.

- :func:`max_angle_separation`: the largest rotor-angle difference between two machines of
  the same island over a trajectory (degrees). The transient-stability verdict used here is
  the common one: *loss of synchronism* when two machines that stay electrically connected
  drift more than ``limit_deg`` (default 180 degrees) apart.
- :func:`critical_clearing_time`: the critical clearing time of a fault family, found by a
  batched bisection: every iteration simulates ``batch`` clearing times in one call and keeps
  the bracket where the verdict changes.
- Speed-deviation index of dissertation eq. 4.7: ``J_LCA,i = integral (omega_i - 1)^2 dt``,
  accumulated by the engine as ``Simulator.j_speed``.
- :func:`performance_index`: the dissertation's performance indices from recorded
  trajectories, per scenario: eq. 3.10, eq. 4.1, eq. 4.7 and eq. 5.1 (see :data:`INDICES`).
"""

from __future__ import annotations

from typing import Callable

import numpy as np


def max_angle_separation(traj, scenario: int = 0, gens=None) -> float:
    """Largest pairwise rotor-angle difference (degrees) among ``gens`` (default: all
    synchronous machines; induction motors have no rotor angle)."""
    if gens is None:
        d = traj.delta[scenario][:, traj.system.sync_slots]
    else:
        d = traj.delta[scenario][:, [traj.gen(g) for g in gens]]
    if d.shape[1] < 2:
        return 0.0
    d = d[np.all(np.isfinite(d), axis=1)]
    return float(np.degrees((d.max(axis=1) - d.min(axis=1)).max())) if len(d) else float("nan")


INDICES = {
    "eq3.10": "sum_i integral(alpha*dw_i^2 + beta*dd_i^2) dt: speed and angle deviations (section 3.4.5)",
    "eq4.1": "sum_i integral(dw_i^2) dt: speed deviations of the DGs (chapter 4 GPSO designs)",
    "eq4.7": "integral(dw_i^2) dt per agent (J_LCA,i), summed over the chosen machines",
    "eq5.1": "sum_i integral(alpha*|dw_i| + beta*|dd_i|) dt: speed and angle deviations (chapter 5; "
             "the printed equation is garbled, read as absolute deviations with the eq. 3.10 weights)",
}


def angle_deviation(traj, reference="auto") -> np.ndarray:
    """Rotor-angle deviations from the initial angles, rad, shape ``(B, T, ng)``.

    ``reference``: ``"frame"`` (the network frame: the infinite bus where there is one),
    ``"coi"`` (inertia-weighted centre of angle of the synchronous machines), a machine id
    (its angle is subtracted), or ``"auto"`` (``frame`` with an infinite bus, else ``coi``).
    """
    system = traj.system
    d = traj.delta
    if reference == "auto":
        reference = "frame" if len(system.infinite_bus) else "coi"
    if reference == "coi":
        sync = system.sync_slots
        m = system.mach[sync, 0]
        ref = (d[:, :, sync] * m).sum(axis=2, keepdims=True) / m.sum()
    elif reference == "frame":
        ref = 0.0
    else:
        ref = d[:, :, [traj.gen(reference)]]
    rel = d - ref
    return rel - rel[:, :1]


def speed_deviation(traj, reference="nominal") -> np.ndarray:
    """Speed deviations, pu, shape ``(B, T, ng)``: from 1 pu (``"nominal"``), from the
    inertia-weighted centre-of-inertia speed of the synchronous machines (``"coi"``: what a PSS
    can act on when no governor holds the system frequency), or from a machine's speed (its id)."""
    w = traj.omega
    if reference == "nominal":
        return w - 1.0
    if reference == "coi":
        sync = traj.system.sync_slots
        m = traj.system.mach[sync, 0]
        return w - (w[:, :, sync] * m).sum(axis=2, keepdims=True) / m.sum()
    return w - w[:, :, [traj.gen(reference)]]


def performance_index(traj, index: str = "eq4.1", gens=None, alpha: float = 1.0, beta: float = 1.0,
                      reference="auto", t_from: float = 0.0, speed_reference="nominal") -> np.ndarray:
    """Performance index of every scenario of ``traj`` (shape ``(B,)``), trapezoidal in time.

    ``gens``: machine ids included (default: every synchronous machine); ``alpha``, ``beta``:
    weights on speed (pu) and angle (rad) deviations for eq. 3.10 / 5.1; ``reference``: the angle
    reference (:func:`angle_deviation`); ``speed_reference``: see :func:`speed_deviation`;
    ``t_from``: integrate from this time (s). A scenario stopped early (NaN records) gets ``inf``.
    """
    if index not in INDICES:
        raise ValueError(f"index: must be one of {sorted(INDICES)}, got {index!r}")
    system = traj.system
    cols = system.sync_slots if gens is None else [traj.gen(g) for g in gens]
    keep = traj.t >= t_from - 1e-12
    t = traj.t[keep]
    dw = speed_deviation(traj, speed_reference)[:, keep][:, :, cols]
    if index in ("eq4.1", "eq4.7"):
        f = dw ** 2
    else:
        dd = angle_deviation(traj, reference)[:, keep][:, :, cols]
        f = alpha * dw ** 2 + beta * dd ** 2 if index == "eq3.10" else alpha * np.abs(dw) + beta * np.abs(dd)
    g = f.sum(axis=2)
    j = 0.5 * ((g[:, 1:] + g[:, :-1]) * np.diff(t)).sum(axis=1)
    return np.where(np.isfinite(j), j, np.inf)


def is_synchronous(traj, sim, scenario: int = 0, limit_deg: float = 180.0, gens=None) -> bool:
    """True when the scenario ran to the end and no two machines separated by ``limit_deg``."""
    if sim.status[scenario] != 0:
        return False
    return max_angle_separation(traj, scenario, gens) < limit_deg


def critical_clearing_time(make_sim: Callable, events_for: Callable, t_fault: float, lo: float, hi: float,
                           t_end: float, tol: float = 1e-3, batch: int = 16, limit_deg: float = 180.0,
                           gens=None, stable_fn: Callable = None) -> tuple:
    """Bracket the critical clearing time of ``events_for(t_clear)`` to within ``tol`` seconds.

    ``make_sim(batch)`` returns a fresh ``Simulator`` with that many scenarios (record at least
    "gens"); ``events_for(t_clear)`` returns the events of one scenario. ``lo`` must be a stable
    and ``hi`` an unstable clearing time (checked). ``stable_fn(sim, traj, b)`` decides a
    scenario (default: :func:`is_synchronous` over all machines). Returns ``(t_stable, t_unstable)``.
    """
    if stable_fn is None:
        def stable_fn(sim, traj, b):
            return is_synchronous(traj, sim, b, limit_deg, gens)
    if not t_fault < lo < hi < t_end:
        raise ValueError(f"need t_fault < lo < hi < t_end, got {t_fault}, {lo}, {hi}, {t_end}")
    first = True
    while hi - lo > tol or first:
        grid = np.linspace(lo, hi, batch)
        sim = make_sim(batch)
        for b, tc in enumerate(grid):
            sim.add_events(events_for(float(tc)), scenarios=[b])
        traj = sim.run(t_end)
        stable = np.array([stable_fn(sim, traj, b) for b in range(batch)])
        if first:
            if not stable[0]:
                raise ValueError(f"critical_clearing_time: the lower bound {lo} s is already unstable")
            if stable[-1]:
                raise ValueError(f"critical_clearing_time: the upper bound {hi} s is still stable")
            first = False
        k = int(np.argmin(stable))          # first unstable clearing time
        lo, hi = float(grid[k - 1]), float(grid[k])
    return lo, hi


def islands(sim, scenario: int) -> list:
    """Electrical islands of a scenario's present network condition.

    Returns a list of dicts ``{"machines": [slot, ...], "infinite_bus": bool}``, one per island
    that holds at least one online synchronous machine or an infinite bus.
    """
    system = sim.system
    cond = sim._cond[scenario]
    labels = system.islands(cond.line_on)
    out = {}
    for g in system.sync_slots:
        if cond.gen_on[g]:
            island = out.setdefault(labels[system.gen_bus[g]], {"machines": [], "infinite_bus": False})
            island["machines"].append(int(g))
    for b in system.infinite_bus:
        out.setdefault(labels[b], {"machines": [], "infinite_bus": False})["infinite_bus"] = True
    return list(out.values())


def verdict(sim, traj, scenario: int = 0, limit_deg: float = 180.0, speed_band: float = 0.05,
            window_s: float = 1.0, drift_s: float = None, last_event_s: float = 0.0) -> dict:
    """Transient-stability verdict of one scenario, island by island.

    - ``diverged``: the engine stopped the scenario (non-finite state or speed out of range);
    - ``loss of synchronism``: two machines of one island, or a machine and the infinite bus of
      its island, more than ``limit_deg`` apart at some instant (angles relative to the infinite
      bus are its network-frame angles);
    - ``frequency``: in an island without an infinite bus, a machine speed outside
      ``1 +- speed_band`` pu over the last ``window_s`` seconds (no frequency control holds it);
      with ``drift_s`` (s) also an island still drifting away from 1 pu: its machines' mean
      speed, moving away from 1 pu at the rate of a least-squares line over the last
      ``window_s``, would leave the band within ``drift_s`` (a run that ends while an island's
      frequency is still falling is not called stable because it ended early); the trend is
      only judged on a full ``window_s`` after ``last_event_s`` (s: the last switching, e.g. the
      fault's clearing), since the swings right after it are no trend. ``None`` (the
      default, used by the CCT search that calibrated the frozen scenario sets) checks the band only;
    - ``stable`` otherwise. The island structure is the one at the end of the run.
    """
    if sim.status[scenario] != 0:
        return {"verdict": "diverged", "detail": sim.status_text(scenario)}
    d = traj.delta[scenario]
    w = traj.omega[scenario]
    late = traj.t >= traj.t[-1] - window_s
    worst = 0.0
    for isl in islands(sim, scenario):
        m = isl["machines"]
        if not m:
            continue
        angles = d[:, m]
        if isl["infinite_bus"]:
            angles = np.column_stack([angles, np.zeros(len(d))])
        if angles.shape[1] >= 2:
            sep = float(np.degrees((angles.max(axis=1) - angles.min(axis=1)).max()))
            worst = max(worst, sep)
            if sep > limit_deg:
                return {"verdict": "loss of synchronism", "detail": f"separation {sep:.0f} deg", "max_sep_deg": sep}
        if not isl["infinite_bus"] and np.abs(w[late][:, m] - 1).max() > speed_band:
            return {"verdict": "frequency", "detail": "island speed outside the band", "max_sep_deg": worst}
        if not isl["infinite_bus"] and drift_s is not None and traj.t[-1] - window_s >= last_event_s:
            mean = w[late][:, m].mean(axis=1)
            rate = float(np.polyfit(traj.t[late], mean, 1)[0])
            dev = float(mean[-1] - 1.0)
            if rate * dev > 0 and abs(dev + rate * drift_s) > speed_band:
                return {"verdict": "frequency", "detail": f"island speed drifting at {rate:+.4f} pu/s",
                        "max_sep_deg": worst, "rate_pu_per_s": rate}
    return {"verdict": "stable", "detail": "", "max_sep_deg": worst}
