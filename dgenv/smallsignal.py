"""Small-signal analysis: linearisation at an operating point, modes, damping, participation.

Method
------
The simulator's model is a DAE whose algebraic part (the network, ``V = Zred I + Vc`` with the
ZIP loads iterated inside) is solved inside every evaluation of the compiled state derivative
``f(x)`` (``dgenv.sim.kernel._evaluate``). A finite difference of ``f`` therefore differentiates
the *reduced* system ``x' = f(x, y(x))`` directly: its Jacobian is the state matrix
``A = f_x - f_y g_y^-1 g_x`` that ANDES's ``EIG`` routine forms from its analytic Jacobians
(ANDES documentation, "Eigenvalue analysis", ``andes.routines.eig.EIG.calc_As``), up to the
truncation error of the difference.

* **Central differences**, column ``j`` of ``A``: ``(f(x0 + h_j e_j) - f(x0 - h_j e_j)) / (2 h_j)``,
  with ``h_j = step * s_j``, ``s_j = max(1, |x0_j|)`` for per-unit states (rad, pu) and
  ``s_j = |x0_j|`` for the fuel cell's physical states (A, kmol/s, atm). The error is
  ``h^2 |f'''| / 6`` (truncation) plus ``eps |f| / h`` (round-off, ``eps = 2.2e-16``), smallest
  near ``h = (3 eps)^(1/3) = 9e-6``: the default ``step`` is ``1e-5`` (relative error ~1e-10).
  With constant-current or constant-power loads the network is a fixed-point iteration that
  stops at a change below 1e-10 pu, a noise ``delta ~ 1e-11`` in ``f`` that replaces ``eps``:
  the optimum moves to ``(3 delta)^(1/3) ~ 3e-4``, the default ``step`` for such cases.
  ``richardson=True`` also differences with ``2h`` and reports
  ``|A_h - A_2h| / 3``, the estimated truncation error of ``A_h`` (``SmallSignalResult.fd_error``,
  relative, on the state-scaled matrix).
* The **forward and backward differences** come free from the same evaluations; where they
  disagree by more than 1 % of the row's largest (scaled) entry, ``f`` has a kink at ``x0``
  (a limiter or anti-windup block exactly at its limit) and the central difference is the mean
  of two slopes: such entries are listed in ``SmallSignalResult.nonsmooth``.
* All perturbed states of all scenarios are evaluated in one compiled call
  (``dgenv.sim.kernel.derivatives_many``, serial: at ~1 us per evaluation a thread pool costs more than it
  saves); for ``wscc9`` (30 states, 61 evaluations) the Jacobian takes about 0.5 ms and the
  whole :func:`linearise` of a prepared ``DynamicSystem`` about 2 ms after compilation.

Active states
-------------
Each machine slot owns ``layout.NSTATE = 18`` state columns; most devices use a few of them.
The active set is decided from the device types and parameters exactly as the kernel branches
(:func:`active_state_mask`): GENROU all six machine states, GENCLS only ``delta, omega`` (its
flux columns hold constants), Motor3 ``omega, e1q, e1d``, SOFC its nine stack/PCU states (the
four PCU states only while it is connected; ``X_OMEGA`` is a constant 1), SEXS two, EXST1 four
(``vm`` only with ``TR > 0``, ``ll`` only with ``TB > 0``), IEEEST three when in service
(lead-lag states only with a non-zero lag constant), GAST three, ROWEN four (``cb`` only with
``ECR > 0``) plus the LFPI/RGOV integrator when present. Every evaluation then checks that the
kernel wrote exactly 0 into every inactive derivative; a non-zero one means the mask is out of
date with the models and raises ``RuntimeError`` instead of silently dropping a state.
Excluded columns never produce the spurious zero eigenvalues an unused state would.

Genuine zero eigenvalues remain where the physics has them (ANDES shows them too): without an
infinite bus (``wscc9``, ``aens``) a uniform rotation of all angles changes nothing (one zero
eigenvalue), and with ``D = 0`` and no governor a uniform speed deviation is not restored
either (a second one, a Jordan block with the first). A finite difference perturbs such a
block to a pair of size ``sqrt(error)``, about 1e-4 1/s; eigenvalues with ``|lambda|`` below
``zero_tol`` (default 1e-3 1/s) are reported as zero modes with an undefined (NaN) damping.

Modal quantities (P. Kundur, *Power System Stability and Control*, McGraw-Hill 1994, ch. 12,
sec. 12.2): for ``lambda = sigma + j omega`` the damping ratio is
``zeta = -sigma / sqrt(sigma^2 + omega^2)`` and the frequency ``f = |omega| / (2 pi)`` Hz; with
right eigenvectors ``phi_i`` and left eigenvectors ``psi_i`` normalised to ``psi_i phi_i = 1``
the participation factor of state ``k`` in mode ``i`` is ``p_ki = phi_ki psi_ik`` (complex; its
sum over ``k`` is 1), and the normalised participation factors are
``|p_ki| / sum_k |p_ki|`` (non-negative, each mode sums to 1; the normalisation ANDES uses).
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from typing import Iterable, Optional, Sequence

import numpy as np
import scipy.linalg

from .atomic import write_text_atomic
from .sim import layout as L
from .sim.kernels import for_system
from .sim.models import (
    BLOCKS,
    REGISTRY,
    block_start,
    by_family,
    by_group,
    controlled_machines,
    kernel_module,
    module,
    slot_states,
)

__all__ = [
    "SmallSignalResult", "NotAtEquilibriumError", "linearise", "linearise_batch", "eigen_analysis",
    "active_state_mask", "state_names", "damping_ratio", "frequency_hz", "min_damping_ratio",
    "PssDampingObjective", "damping_for_pss", "with_stabiliser", "with_ieeest", "add_cli", "cli_main",
    "stability_margin", "damping_batch",
]

STEP = 1e-5              # relative central-difference step, exact network solve
STEP_ITERATED = 3e-4     # relative step when the ZIP loads are iterated (noise ~1e-11)
EQ_TOL = 1e-6            # equilibrium tolerance on max |dx/dt| / scale, 1/s
ZERO_TOL = 1e-3          # |lambda| below this (1/s) is a zero mode
NONSMOOTH_TOL = 1e-2     # |forward - backward| / row scale above this flags a kink
FREQ_BAND = (0.1, 3.0)   # Hz, electromechanical band for the damping objective
_MAX_ROWS = 40000        # perturbed states per compiled call



class NotAtEquilibriumError(ValueError):
    """The point to linearise is not an equilibrium (``max |dx/dt| / scale > eq_tol``)."""


# ----------------------------------------------------------------------------------------------
# compiled batch evaluation


# ----------------------------------------------------------------------------------------------
# operating points


@dataclass
class _Points:
    """Scenarios to linearise: states, parameter rows and network conditions (batched)."""

    system: object
    x: np.ndarray          # (B, ng, NSTATE)
    mp: np.ndarray
    ep: np.ndarray
    pp: np.ndarray
    gp: np.ndarray
    cur: np.ndarray        # (B,) network condition of each scenario, index into the pools
    pools: tuple           # (zpool, vcpool, gonpool, zspool)
    t: float
    labels: list           # scenario labels for messages


def _load(case, without=()):
    from .cases import load_case
    from .cases.loader import CaseError

    try:
        return load_case(case, without=tuple(without))
    except CaseError as exc:
        raise ValueError(f"case: {exc}") from None


def _system_of(target, without=()):
    from .sim.engine import Simulator
    from .sim.system import DynamicSystem

    if isinstance(target, Simulator):
        return target.system
    if isinstance(target, DynamicSystem):
        return target
    if hasattr(target, "models") and hasattr(target, "records"):
        return DynamicSystem(target)
    if isinstance(target, (str, os.PathLike, dict)):
        return DynamicSystem(_load(target, without))
    raise ValueError(f"case: expected a case name, path, dict, Case, DynamicSystem or Simulator, "
                     f"got {type(target).__name__}")


def _points(target, scenarios=None, without=()) -> _Points:
    """The operating point(s) of ``target``: a case (its initial point) or a Simulator's scenarios now."""
    from .sim.engine import Simulator

    if isinstance(target, Simulator):
        sim = target
        if scenarios is None:
            scen = np.arange(sim.batch)
        else:
            scen = np.atleast_1d(np.asarray(scenarios))
            if scen.dtype.kind not in "iu" or scen.ndim != 1:
                raise ValueError(f"scenario: expected integer scenario indices, got {scenarios!r}")
            if scen.size == 0 or scen.min() < 0 or scen.max() >= sim.batch:
                raise ValueError(f"scenario: {scenarios!r} out of range [0, {sim.batch})")
        bad = [int(b) for b in scen if sim.status[b] != 0]
        if bad:
            raise ValueError(f"scenario: {bad[0]} has stopped ({sim.status_text(bad[0])}); nothing to linearise")
        other = [int(b) for b in scen if sim.point[b] != 0]
        if other:
            raise ValueError(f"scenario: {other[0]} runs at operating point {int(sim.point[other[0]])} of the "
                             f"Simulator (add_point); linearise a Simulator built on that point's system")
        zp, vcp, _, _, gonp, zsp = sim._stack()[:6]
        return _Points(sim.system, sim.x[scen].copy(), sim.mach[scen], sim.exc[scen], sim.pss[scen], sim.gov[scen],
                       sim._cur[scen].astype(np.int64), (zp, vcp, gonp, zsp), sim.t,
                       [f"scenario {int(b)}" for b in scen])
    sys_ = _system_of(target, without)
    z, vc, _, _, gon, zscale = sys_.reduce(sys_.initial_condition())
    pools = tuple(np.ascontiguousarray(a[None]) for a in (z, vc, gon, zscale))
    one = lambda a: a[None].copy()  # noqa: E731
    return _Points(sys_, one(sys_.x0), one(sys_.mach), one(sys_.exc), one(sys_.pss), one(sys_.gov),
                   np.zeros(1, dtype=np.int64), pools, 0.0, ["initial point"])


# ----------------------------------------------------------------------------------------------
# active states and names


def _mask_arrays(mp, ep, pp, gp, gon) -> np.ndarray:
    """Active-state mask (B, ng, NSTATE) from batched parameter rows and connection flags (B, ng):
    the union of each model's ``active_states`` on the slots whose rows are of that model
    (controllers only on the machines they drive)."""
    bsz, ng = mp.shape[:2]
    m = np.zeros((bsz, ng, L.NSTATE), dtype=bool)
    rows = {"mach": mp, "exc": ep, "pss": pp, "gov": gp}
    kind = mp[:, :, L.M_KIND]
    driven = np.isin(kind, [REGISTRY[n].code for n in controlled_machines()])
    for family in BLOCKS:
        row, k0 = rows[family], block_start(family)
        for name in by_family(family):
            spec, mod = REGISTRY[name], kernel_module(name)
            if not hasattr(mod, "active_states"):
                continue
            sel = np.ones((bsz, ng), dtype=bool) if family == "mach" else driven.copy()
            if spec.typed:
                sel &= row[:, :, L.TYPE_COLUMN[family]] == spec.code
            for k, on in mod.active_states(row, mp, gon).items():
                m[:, :, k0 + k] |= sel & on
    return m


def _target_points(target, scenario, without=()) -> _Points:
    """One operating point: scenario ``scenario`` of a Simulator, or a case's initial point."""
    if _is_sim(target):
        if without:
            raise ValueError("without: applies to a case, not to a Simulator (build it from the reduced case)")
        if isinstance(scenario, bool) or not isinstance(scenario, (int, np.integer)):
            raise ValueError(f"scenario: expected an integer, got {scenario!r}")
        return _points(target, [int(scenario)])
    if scenario != 0:
        raise ValueError(f"scenario: a case has one operating point (scenario 0), got {scenario!r}")
    return _points(target, None, without)


def _point_mask(pts: _Points) -> np.ndarray:
    gon = pts.pools[2][pts.cur]
    return _mask_arrays(pts.mp, pts.ep, pts.pp, pts.gp, gon)


def _names(system, mask2d: np.ndarray) -> list:
    """``"<model> <idx> <state>"`` of each active state of one scenario (row-major slot order);
    the labels are the models' declared states (``models.slot_states``)."""
    labels = {}
    for (model, idx), g in system.slot_of.items():
        for k, label in slot_states(model).items():
            labels[(g, k)] = (model, idx, label)
    out = []
    for g, k in zip(*np.nonzero(mask2d)):
        model, idx, label = labels.get((int(g), int(k)), ("slot", g, L.STATE_NAMES[k]))
        out.append(f"{model} {idx} {label}")
    return out


def active_state_mask(target, scenario: int = 0) -> np.ndarray:
    """Boolean (ng, NSTATE) mask of the states ``target`` actually integrates.

    ``target``: case name/path/dict/``Case``, ``DynamicSystem`` or ``Simulator`` (its scenario
    ``scenario`` with its present parameters and connection state). See the module docstring.
    """
    return _point_mask(_target_points(target, scenario))[0]


def state_names(target, scenario: int = 0) -> list:
    """Names ``"<model> <idx> <state>"`` (e.g. ``"GENROU G2 delta"``, ``"EXST1 EXST1_G3 vr"``)
    of the active states of ``target``, in the row order of ``A``."""
    pts = _target_points(target, scenario)
    return _names(pts.system, _point_mask(pts)[0])


def _is_sim(target) -> bool:
    from .sim.engine import Simulator

    return isinstance(target, Simulator)


def _scales(x: np.ndarray, mp: np.ndarray) -> np.ndarray:
    """Per-state perturbation scale (B, ng, NSTATE): ``max(1, |x|)``, or ``|x|`` for the states a
    machine model declares in physical units (``PHYSICAL_STATES``: the SOFC's A, kmol/s, atm)."""
    s = np.maximum(1.0, np.abs(x))
    for name in by_family("mach"):
        sel = mp[:, :, L.M_KIND] == REGISTRY[name].code
        for k in getattr(module(name), "PHYSICAL_STATES", ()):
            ax = np.abs(x[:, :, k])
            s[:, :, k] = np.where(sel & (ax > 0.0), ax, s[:, :, k])
    return s


# ----------------------------------------------------------------------------------------------
# Jacobians


@dataclass
class _Jac:
    A: np.ndarray
    idx: np.ndarray        # flat indices (into ng*NSTATE) of the active states
    residual: np.ndarray   # |f(x0)| / scale on the active states, 1/s
    nonsmooth: list        # (row, col) positions in A
    fd_error: Optional[float]


def _jacobians(pts: _Points, step: float, richardson: bool) -> list:
    """Central-difference state matrices of every scenario of ``pts``."""
    bsz, ng, ns = pts.x.shape
    mask = _point_mask(pts).reshape(bsz, ng * ns)
    scale = _scales(pts.x, pts.mp).reshape(bsz, ng * ns)
    xflat = pts.x.reshape(bsz, ng * ns)
    sys_ = pts.system
    zp, vcp, gonp, zsp = pts.pools
    nsets = 2 if richardson else 1
    out = [None] * bsz
    b0 = 0
    while b0 < bsz:
        rows, b1 = 0, b0
        while b1 < bsz and (b1 == b0 or rows + (1 + 2 * nsets * mask[b1].sum()) <= _MAX_ROWS):
            rows += 1 + 2 * nsets * int(mask[b1].sum())
            b1 += 1
        xs = np.empty((rows, ng * ns))
        scen = np.empty(rows, dtype=np.int64)
        layout = []
        r = 0
        for b in range(b0, b1):
            idx = np.flatnonzero(mask[b])
            n = idx.size
            h = step * scale[b, idx]
            blk = 1 + 2 * nsets * n
            xs[r:r + blk] = xflat[b]
            pos = np.arange(n)
            for s in range(nsets):
                hs = h * (s + 1)
                xs[r + 1 + (2 * s) * n + pos, idx] += hs
                xs[r + 1 + (2 * s + 1) * n + pos, idx] -= hs
            scen[r:r + blk] = b
            layout.append((b, r, idx, h))
            r += blk
        f = np.zeros((rows, ng, ns))
        for_system(sys_).derivatives_many(xs.reshape(rows, ng, ns), scen, pts.cur[scen], pts.mp, pts.ep, pts.pp, pts.gp,
                                          zp, vcp, gonp, zsp, sys_.zip_si, sys_.zip_sp, sys_.zip_vmin, f)
        f = f.reshape(rows, ng * ns)
        for b, r, idx, h in layout:
            n = idx.size
            blk = f[r:r + 1 + 2 * nsets * n]
            inactive = ~mask[b]
            if np.any(blk[:, inactive] != 0.0):
                bad = np.flatnonzero(np.any(blk[:, inactive] != 0.0, axis=0))[0]
                flat = np.flatnonzero(inactive)[bad]
                raise RuntimeError(f"{sys_.case.name}: the kernel writes a derivative to state column "
                                   f"{L.STATE_NAMES[flat % ns]} of slot {flat // ns}, which the active-state "
                                   "mask of dgenv.smallsignal treats as unused: update _mask_arrays")
            f0 = blk[0, idx]
            fp = blk[1:1 + n][:, idx]
            fm = blk[1 + n:1 + 2 * n][:, idx]
            a = ((fp - fm) / (2.0 * h[:, None])).T
            s_i = scale[b, idx]
            hat = a * s_i[None, :] / s_i[:, None]
            rowmax = np.abs(hat).max(axis=1, keepdims=True)
            jump = np.abs((fp + fm - 2.0 * f0[None, :]) / h[:, None]).T * s_i[None, :] / s_i[:, None]
            kinks = np.argwhere((jump > NONSMOOTH_TOL * rowmax) & (rowmax > 0.0))
            fd_err = None
            if richardson:
                fp2 = blk[1 + 2 * n:1 + 3 * n][:, idx]
                fm2 = blk[1 + 3 * n:1 + 4 * n][:, idx]
                a2 = ((fp2 - fm2) / (4.0 * h[:, None])).T
                hat2 = a2 * s_i[None, :] / s_i[:, None]
                big = np.abs(hat).max()
                fd_err = float(np.abs(hat - hat2).max() / 3.0 / big) if big > 0 else 0.0
            out[b] = _Jac(a, idx, np.abs(f0) / s_i, [tuple(map(int, k)) for k in kinks], fd_err)
        b0 = b1
    return out


# ----------------------------------------------------------------------------------------------
# modal analysis


def damping_ratio(eigenvalues) -> np.ndarray:
    """Damping ratio ``zeta = -Re(lambda) / |lambda|`` (Kundur 1994, sec. 12.2); NaN for ``lambda = 0``."""
    lam = np.asarray(eigenvalues, dtype=complex)
    mag = np.abs(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mag > 0.0, -lam.real / np.where(mag > 0.0, mag, 1.0), np.nan)


def frequency_hz(eigenvalues) -> np.ndarray:
    """Oscillation frequency ``|Im(lambda)| / (2 pi)``, Hz, of eigenvalues in 1/s."""
    return np.abs(np.asarray(eigenvalues, dtype=complex).imag) / (2.0 * math.pi)


def _order(lam: np.ndarray) -> np.ndarray:
    """Least damped (largest real part) first; of a conjugate pair the positive frequency first."""
    return np.lexsort((-lam.imag, -np.round(lam.real, 12)))


@dataclass
class SmallSignalResult:
    """Linearisation of one operating point and its modes.

    Attributes (``n`` active states, modes sorted by decreasing real part):
    ``A`` (n, n) state matrix, 1/s (entries in units of row state per column state per s);
    ``states`` names ``"<model> <idx> <state>"``; ``eigenvalues`` (n,) complex, 1/s;
    ``damping`` (n,) ratio (NaN for zero modes); ``freq_hz`` (n,) Hz; ``participation``
    (n_states, n_modes) normalised participation factors (columns sum to 1);
    ``participation_complex`` Kundur's ``p_ki = phi_ki psi_ik`` (columns sum to 1);
    ``right`` (columns ``phi_i``) and ``left`` (rows ``psi_i``, ``psi_i phi_i = 1``) eigenvectors;
    ``residual`` the largest ``|dx/dt| / scale`` (1/s) at the point and ``residual_state`` where;
    ``step`` the relative difference step; ``fd_error`` the Richardson estimate (or None);
    ``nonsmooth`` ``"row <- column"`` entries where ``f`` has a kink; ``zero_tol`` (1/s);
    ``case``, ``t`` (s) and ``point`` describe where the linearisation was taken.
    """

    A: np.ndarray
    states: list
    eigenvalues: np.ndarray
    damping: np.ndarray
    freq_hz: np.ndarray
    participation: np.ndarray
    participation_complex: np.ndarray
    right: np.ndarray
    left: np.ndarray
    zero_tol: float = ZERO_TOL
    case: str = ""
    point: str = ""
    t: float = 0.0
    residual: float = 0.0
    residual_state: str = ""
    step: float = float("nan")
    fd_error: Optional[float] = None
    nonsmooth: list = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.eigenvalues)

    @property
    def is_zero(self) -> np.ndarray:
        """Modes with ``|lambda| < zero_tol`` (angle reference, undamped speed, pure integrators)."""
        return np.abs(self.eigenvalues) < self.zero_tol

    def dominant_states(self, mode: int, top: int = 3, rel: float = 0.2) -> list:
        """``[(state, participation), ...]`` of mode ``mode``: the states with at least ``rel``
        times the mode's largest normalised participation, at most ``top``, largest first."""
        if not 0 <= mode < self.n:
            raise ValueError(f"mode: {mode} out of range [0, {self.n})")
        p = self.participation[:, mode]
        order = np.argsort(-p, kind="stable")[:top]
        return [(self.states[k], float(p[k])) for k in order if p[k] >= rel * p[order[0]]]

    @property
    def dominant(self) -> list:
        """Dominant states of every mode (names, see :meth:`dominant_states`)."""
        return [[s for s, _ in self.dominant_states(i)] for i in range(self.n)]

    def modes(self, freq_band=None, oscillatory: bool = False) -> np.ndarray:
        """Indices of the modes with ``Im > 0`` (``oscillatory``) and, if given, ``freq_band`` (Hz)."""
        keep = ~self.is_zero
        if oscillatory or freq_band is not None:
            keep &= self.eigenvalues.imag > 0
        if freq_band is not None:
            lo, hi = _band(freq_band)
            keep &= (self.freq_hz >= lo) & (self.freq_hz <= hi)
        return np.flatnonzero(keep)

    def min_damping(self, freq_band=FREQ_BAND) -> float:
        """Smallest damping ratio of the oscillatory modes in ``freq_band`` (Hz); NaN if none."""
        k = self.modes(freq_band)
        return float(self.damping[k].min()) if k.size else float("nan")

    def to_dict(self, top: int = 3) -> dict:
        """JSON-ready summary: case, point, residual, step, one entry per mode (NaN -> None)."""
        def num(v):
            return None if v is None or not np.isfinite(v) else float(v)

        return {
            "case": self.case, "point": self.point, "t": self.t, "n_states": self.n,
            "states": list(self.states), "residual": num(self.residual), "residual_state": self.residual_state,
            "step": num(self.step), "fd_error": num(self.fd_error), "zero_tol": self.zero_tol,
            "nonsmooth": list(self.nonsmooth),
            "modes": [{"mode": i, "real": float(lam.real), "imag": float(lam.imag),
                       "freq_hz": float(self.freq_hz[i]), "damping": num(self.damping[i]),
                       "zero": bool(self.is_zero[i]),
                       "dominant": [[s, round(p, 6)] for s, p in self.dominant_states(i, top)]}
                      for i, lam in enumerate(self.eigenvalues)],
        }

    def csv_text(self, top: int = 3) -> str:
        """The modes as CSV: mode, real (1/s), imag (rad/s), freq_hz, damping, zero, dominant."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["mode", "real", "imag", "freq_hz", "damping", "zero", "dominant"])
        for i, lam in enumerate(self.eigenvalues):
            dom = "; ".join(f"{s}:{p:.3f}" for s, p in self.dominant_states(i, top))
            d = self.damping[i]
            w.writerow([i, repr(float(lam.real)), repr(float(lam.imag)), f"{self.freq_hz[i]:.6g}",
                        "" if not np.isfinite(d) else f"{d:.6g}", int(self.is_zero[i]), dom])
        return buf.getvalue()

    def to_csv(self, path, top: int = 3) -> None:
        """Write :meth:`csv_text` to ``path`` atomically (:func:`dgenv.atomic.write_text_atomic`)."""
        write_text_atomic(path, self.csv_text(top), newline="")

    def table(self, top: int = 3, only=None) -> str:
        """Human-readable mode table (``only``: indices to show, default all)."""
        lines = [f"{'mode':>4} {'real 1/s':>12} {'imag rad/s':>12} {'f Hz':>8} {'zeta':>8}  dominant states"]
        for i in (range(self.n) if only is None else only):
            lam = self.eigenvalues[i]
            d = self.damping[i]
            dom = ", ".join(f"{s} ({p:.2f})" for s, p in self.dominant_states(i, top))
            zeta = "zero" if self.is_zero[i] else f"{d:8.4f}"
            lines.append(f"{i:4d} {lam.real:12.5f} {lam.imag:12.5f} {self.freq_hz[i]:8.4f} {zeta:>8}  {dom}")
        return "\n".join(lines)


def _band(freq_band):
    try:
        lo, hi = (float(v) for v in freq_band)
    except (TypeError, ValueError):
        raise ValueError(f"freq_band: expected (low, high) in Hz, got {freq_band!r}") from None
    if not (0.0 <= lo < hi):
        raise ValueError(f"freq_band: need 0 <= low < high, got {freq_band!r}")
    return lo, hi


def eigen_analysis(A, states: Optional[Sequence[str]] = None, *, zero_tol: float = ZERO_TOL) -> SmallSignalResult:
    """Eigenvalues, damping, frequencies and participation factors of a state matrix ``A`` (1/s).

    Left and right eigenvectors come from one LAPACK call (``scipy.linalg.eig``), the left ones
    scaled to ``psi_i phi_i = 1`` (Kundur 1994, sec. 12.2); this stays well defined for the
    nearly defective zero pair of a system without an angle reference, where ``inv(phi)`` is not.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"A: expected a non-empty square matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("A: non-finite entries")
    n = A.shape[0]
    if states is None:
        states = [f"x{k}" for k in range(n)]
    if len(states) != n:
        raise ValueError(f"states: {len(states)} names for {n} states")
    lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    order = _order(lam)
    lam, vl, vr = lam[order], vl[:, order], vr[:, order]
    psi = vl.conj().T                                   # rows: left eigenvectors, psi A = lambda psi
    dots = np.einsum("ik,ki->i", psi, vr)
    tiny = np.abs(dots) < 1e-300
    psi = psi / np.where(tiny, 1.0, dots)[:, None]
    pc = vr * psi.T                                     # p_ki = phi_ki psi_ik
    mag = np.abs(pc)
    tot = mag.sum(axis=0)
    part = mag / np.where(tot > 0, tot, 1.0)
    damp = damping_ratio(lam)
    damp = np.where(np.abs(lam) < zero_tol, np.nan, damp)
    return SmallSignalResult(A=A, states=list(states), eigenvalues=lam, damping=damp, freq_hz=frequency_hz(lam),
                             participation=part, participation_complex=pc, right=vr, left=psi, zero_tol=zero_tol)


def _check_eq(pts: _Points, jac: _Jac, names: list, b: int, eq_tol: float):
    k = int(np.argmax(jac.residual)) if jac.residual.size else 0
    r = float(jac.residual[k]) if jac.residual.size else 0.0
    if r > eq_tol:
        raise NotAtEquilibriumError(
            f"{pts.system.case.name} ({pts.labels[b]}, t = {pts.t:g} s) is not at an equilibrium: "
            f"|dx/dt| / scale = {r:.3g} 1/s at {names[k]} exceeds eq_tol = {eq_tol:g} 1/s; "
            "pass check_equilibrium=False to linearise anyway")
    return r, names[k] if names else ""


def _default_step(system, step):
    if step is None:
        return STEP_ITERATED if system.nz > 0 else STEP
    if not (isinstance(step, (int, float)) and 0.0 < step < 0.1):
        raise ValueError(f"step: expected a relative step in (0, 0.1), got {step!r}")
    return float(step)


def linearise(target, *, scenario: int = 0, step: Optional[float] = None, check_equilibrium: bool = True,
              eq_tol: float = EQ_TOL, richardson: bool = False, zero_tol: float = ZERO_TOL,
              without: Iterable[str] = ()) -> SmallSignalResult:
    """Linearise ``target`` at its operating point and analyse its modes.

    Parameters
    ----------
    target : str, path, dict, Case, DynamicSystem or Simulator
        A case (linearised at its initial, power-flow point) or a ``Simulator``, whose scenario
        ``scenario`` is linearised at its present state with its present parameters
        (``set_param``) and network condition.
    step : float or None
        Relative central-difference step (default 1e-5, or 3e-4 with iterated ZIP loads).
    check_equilibrium : bool
        Raise :class:`NotAtEquilibriumError` when ``max |dx/dt| / scale`` exceeds ``eq_tol``
        (1/s); False linearises anyway (the residual is reported).
    richardson : bool
        Also difference with ``2 step`` and report the truncation estimate ``fd_error``.
    zero_tol : float
        Eigenvalues with ``|lambda| < zero_tol`` (1/s) are zero modes.
    without : iterable of str
        Model sections to drop when ``target`` names a case (as ``load_case(without=...)``).
    """
    pts = _target_points(target, scenario, tuple(without))
    h = _default_step(pts.system, step)
    jac = _jacobians(pts, h, richardson)[0]
    mask2d = _point_mask(pts)[0]
    names = _names(pts.system, mask2d)
    if check_equilibrium:
        res, where = _check_eq(pts, jac, names, 0, eq_tol)
    else:
        k = int(np.argmax(jac.residual))
        res, where = float(jac.residual[k]), names[k]
    out = eigen_analysis(jac.A, names, zero_tol=zero_tol)
    out.case, out.point, out.t = pts.system.case.name, pts.labels[0], pts.t
    out.residual, out.residual_state, out.step, out.fd_error = res, where, h, jac.fd_error
    out.nonsmooth = [f"{names[i]} <- {names[j]}" for i, j in jac.nonsmooth]
    return out


def linearise_batch(sim, scenarios=None, *, step: Optional[float] = None, check_equilibrium: bool = True,
                    eq_tol: float = EQ_TOL) -> list:
    """State matrices of several scenarios of a ``Simulator`` in one compiled evaluation.

    Returns ``[(A, names), ...]`` per scenario (default: all). The active states may differ
    between scenarios (e.g. an IEEEST lag constant set to 0), so each comes with its names.
    """
    if not _is_sim(sim):
        raise ValueError(f"sim: expected a Simulator, got {type(sim).__name__}")
    pts = _points(sim, scenarios)
    h = _default_step(pts.system, step)
    jacs = _jacobians(pts, h, False)
    masks = _point_mask(pts)
    out = []
    cache = {}
    for b, jac in enumerate(jacs):
        key = masks[b].tobytes()
        if key not in cache:
            cache[key] = _names(pts.system, masks[b])
        if check_equilibrium:
            _check_eq(pts, jac, cache[key], b, eq_tol)
        out.append((jac.A, cache[key]))
    return out


# ----------------------------------------------------------------------------------------------
# damping objective


def _oscillatory_min(lam: np.ndarray, lo: float, hi: float, zero_tol: float) -> float:
    f = frequency_hz(lam)
    keep = (lam.imag > 0) & (np.abs(lam) >= zero_tol) & (f >= lo) & (f <= hi)
    return float(damping_ratio(lam[keep]).min()) if np.any(keep) else float("nan")


def min_damping_ratio(a, freq_band=FREQ_BAND, *, zero_tol: float = ZERO_TOL):
    """Smallest damping ratio of the oscillatory modes with frequency in ``freq_band`` (Hz).

    ``a``: a :class:`SmallSignalResult`, a state matrix (n, n) or a stack of them (N, n, n)
    (then an array of N values). NaN where no oscillatory mode lies in the band. This is the
    objective of the linearised PSS design (dissertation sec. 3.4.5): maximise the smallest
    electromechanical damping ratio.
    """
    lo, hi = _band(freq_band)
    if isinstance(a, SmallSignalResult):
        return _oscillatory_min(a.eigenvalues, lo, hi, zero_tol)
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 2 and arr.shape[0] == arr.shape[1]:
        return _oscillatory_min(np.linalg.eigvals(arr), lo, hi, zero_tol)
    if arr.ndim == 3 and arr.shape[1] == arr.shape[2]:
        lam = np.linalg.eigvals(arr)
        return np.array([_oscillatory_min(lam[i], lo, hi, zero_tol) for i in range(arr.shape[0])])
    raise ValueError(f"A: expected a SmallSignalResult, an (n, n) matrix or an (N, n, n) stack, got shape {arr.shape}")


def stability_margin(eigenvalues, freq_band=(0.0, math.inf), *, zero_tol: float = ZERO_TOL) -> float:
    """Smallest damping ratio over every non-zero mode: the oscillatory modes with frequency in
    ``freq_band`` (Hz; default all) by their ``zeta``, and every real mode too, at ``zeta = 1``
    (stable) or ``-1`` (unstable), so that a real unstable mode is never missed. NaN when no
    mode counts (only zero modes). The quantity of the GPSO's small-signal damping check
    (:class:`dgenv.baselines.gpso.GPSOProblem`, ``min_damping``; docs/gpso.md)."""
    lo, hi = _band(freq_band)
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    nz = np.abs(lam) >= zero_tol
    real = np.abs(lam.imag) <= 1e-9 * np.abs(lam)
    f = frequency_hz(lam)
    keep = nz & (real | ((lam.imag > 0) & (f >= lo) & (f <= hi)))
    return float(damping_ratio(lam[keep]).min()) if np.any(keep) else float("nan")


def damping_batch(sim, scenarios=None, *, freq_band=(0.0, math.inf), zero_tol: float = ZERO_TOL,
                  step: Optional[float] = None):
    """``(margin, residual)``, arrays over ``scenarios`` (default all) of a ``Simulator``: the
    :func:`stability_margin` of each scenario's state matrix at its present state and
    parameters, and ``max |dx/dt| / scale`` there (1/s; above :data:`EQ_TOL` the point is no
    equilibrium and the margin means little). All scenarios are linearised in one compiled
    evaluation (:func:`linearise_batch`); about 1 ms per scenario of a 48-state case."""
    if not _is_sim(sim):
        raise ValueError(f"sim: expected a Simulator, got {type(sim).__name__}")
    pts = _points(sim, scenarios)
    jacs = _jacobians(pts, _default_step(pts.system, step), False)
    margin = np.array([stability_margin(np.linalg.eigvals(j.A), freq_band, zero_tol=zero_tol) for j in jacs])
    resid = np.array([float(j.residual.max()) if j.residual.size else 0.0 for j in jacs])
    return margin, resid


def _pss_of(system, gen) -> tuple:
    """``(model, idx)`` of the stabiliser of machine ``gen``."""
    if gen not in system.gen_slot:
        raise ValueError(f"gens: no machine {gen!r} in case {system.case.name} "
                         f"(machines: {', '.join(map(str, system.gen_ids))})")
    g = system.gen_slot[gen]
    for (model, idx), slot in system.slot_of.items():
        if slot == g and model in by_group("pss"):
            return model, idx
    raise ValueError(f"gens: machine {gen!r} has no stabiliser in case {system.case.name} "
                     "(add one with dgenv.smallsignal.with_stabiliser)")


def _id_list(values, name: str, what: str) -> list:
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ValueError(f"{name}: expected a non-empty list of {what}, got {values!r}")
    out = [v.item() if isinstance(v, np.generic) else v for v in values]
    if not out:
        raise ValueError(f"{name}: expected a non-empty list of {what}, got {values!r}")
    return out


class PssDampingObjective:
    """Smallest electromechanical damping ratio as a function of stabiliser (IEEEST) parameters,
    batched.

    ``objective(params)`` with ``params`` of shape (N, len(gens) * len(fields)) (columns:
    for each machine of ``gens`` in order, its ``fields`` in order) returns ``zeta_min`` (N,):
    each row is written with ``Simulator.set_param`` into one scenario of a ``Simulator`` with
    ``batch = N`` (built once per batch size and kept), and every scenario is linearised at the
    case's initial point in one compiled evaluation. The stabiliser's states are zero at that
    point, so it stays an equilibrium whatever its parameters. Invalid parameter values
    (``set_param``'s checks: time constants >= 0, T6 > 0) raise ``ValueError``.

    ``fields``: settable fields of the machines' stabiliser model (``layout.COLUMNS``; IEEEST:
    ``KS``, ``T1`` ... ``T6``).
    ``freq_band``: Hz, the modes the objective looks at (default 0.1-3 Hz).
    """

    def __init__(self, case, gens: Sequence, fields: Sequence[str] = ("KS", "T1", "T2", "T3", "T4"), *,
                 freq_band=FREQ_BAND, zero_tol: float = ZERO_TOL, without: Iterable[str] = ()):
        self.system = _system_of(case, without)
        self.gens = _id_list(gens, "gens", "machine idx")
        self.fields = _id_list(fields, "fields", "stabiliser field names")
        self.pss = [_pss_of(self.system, g) for g in self.gens]
        for model in sorted({m for m, _ in self.pss}):
            cols = L.COLUMNS[model]
            for f in self.fields:
                if f not in cols:
                    raise ValueError(f"fields: {model} has no field {f!r} (fields: {', '.join(sorted(cols))})")
        self.freq_band = _band(freq_band)
        self.zero_tol = float(zero_tol)
        self._sim = None

    @property
    def n_params(self) -> int:
        return len(self.gens) * len(self.fields)

    def simulator(self, n: int):
        """The ``Simulator`` with ``batch = n`` that evaluations use (built on first need)."""
        from .sim.engine import Simulator

        if self._sim is None or self._sim.batch != n:
            self._sim = Simulator(self.system, batch=n, record="none")
        return self._sim

    def __call__(self, params) -> np.ndarray:
        p = np.asarray(params, dtype=float)
        if p.ndim == 1 and p.size == self.n_params:
            p = p[None]
        if p.ndim != 2 or p.shape[1] != self.n_params or p.shape[0] == 0:
            raise ValueError(f"params: expected shape (N, {self.n_params}) = (N, len(gens) * len(fields)) "
                             f"for gens {self.gens} and fields {self.fields}, got {np.shape(params)}")
        if not np.all(np.isfinite(p)):
            raise ValueError("params: values must be finite")
        sim = self.simulator(p.shape[0])
        base = self.system.pss
        for g_i, (model, pss_idx) in enumerate(self.pss):
            slot = self.system.slot_of[(model, pss_idx)]
            sim.pss[:, slot, :] = base[slot]
            for f_i, fld in enumerate(self.fields):
                sim.set_param(model, pss_idx, fld, p[:, g_i * len(self.fields) + f_i])
        pts = _points(sim, None)
        jacs = _jacobians(pts, _default_step(self.system, None), False)
        lo, hi = self.freq_band
        out = np.empty(p.shape[0])
        for b, jac in enumerate(jacs):
            if jac.residual.max() > EQ_TOL:
                _check_eq(pts, jac, _names(self.system, _point_mask(pts)[b]), b, EQ_TOL)
            out[b] = _oscillatory_min(np.linalg.eigvals(jac.A), lo, hi, self.zero_tol)
        return out


def damping_for_pss(case, gens: Sequence, params, fields: Sequence[str] = ("KS", "T1", "T2", "T3", "T4"), *,
                    freq_band=FREQ_BAND, without: Iterable[str] = ()) -> np.ndarray:
    """``zeta_min[N]``: smallest damping ratio in ``freq_band`` (Hz) for each stabiliser parameter row.

    One-shot form of :class:`PssDampingObjective` (keep an instance to reuse its Simulator
    across optimiser iterations). ``params``: (N, len(gens) * len(fields)).
    """
    return PssDampingObjective(case, gens, fields, freq_band=freq_band, without=without)(params)


def with_stabiliser(case, gens: Sequence, model: Optional[str] = None, **fields):
    """A copy of ``case`` with a stabiliser of ``model`` (default: the suite's one ``pss`` model,
    IEEEST with speed input and no filter) on the exciter of each machine in ``gens``: idx
    ``PSS_<gen>``, the model's defaults overridden by ``fields`` (e.g. ``KS=5, T1=0.2``). For PSS
    design on ``wscc9``, which ships without one."""
    from .cases import load_case
    from .cases.loader import CaseError

    model = model or by_group("pss")[0]
    if model not in by_group("pss"):
        raise ValueError(f"model: {model!r} is not a stabiliser model (stabilisers: {', '.join(by_group('pss'))})")
    spec = REGISTRY[model]
    link = next(lk.name for lk in spec.links if set(lk.target) <= set(by_group("exciter")))
    c = case if hasattr(case, "to_dict") else _load(case)
    data = c.to_dict()
    known = {p.name for p in spec.params}
    for k in fields:
        if k not in known:
            raise ValueError(f"fields: {model} has no field {k!r}")
    exc_of = {}
    for m in by_group("exciter"):
        for r in data.get(m, []):
            exc_of[r["syn"]] = r["idx"]
    have = {r[link] for m in by_group("pss") for r in data.get(m, [])}
    recs = []
    for g in gens:
        if g not in exc_of:
            raise ValueError(f"gens: machine {g!r} has no exciter in case {c.name} (a stabiliser feeds an exciter)")
        if exc_of[g] in have:
            raise ValueError(f"gens: machine {g!r} already has a stabiliser")
        recs.append({"idx": f"PSS_{g}", link: exc_of[g], **{k: float(v) for k, v in fields.items()}})
    data[model] = list(data.get(model, [])) + recs
    try:
        return load_case(data)
    except CaseError as exc:
        raise ValueError(f"fields: {exc}") from None


def with_ieeest(case, gens: Sequence, **fields):
    """:func:`with_stabiliser` with the IEEEST model (speed input, no filter)."""
    return with_stabiliser(case, gens, None, **fields)


# ----------------------------------------------------------------------------------------------
# command line


def add_cli(subparsers) -> None:
    """Register ``dgenv eig CASE [--csv FILE] [--top N] [--band LO,HI] [--without M,...]``."""
    p = subparsers.add_parser("eig", help="small-signal analysis: eigenvalues, damping, dominant states")
    p.add_argument("case", help="shipped case name or path to a case JSON file")
    p.add_argument("--csv", metavar="FILE", help="write every mode to this CSV file")
    p.add_argument("--top", type=int, default=3, metavar="N", help="dominant states listed per mode (default 3)")
    p.add_argument("--band", default="0.1,3.0", metavar="LO,HI",
                   help="frequency band for the smallest damping ratio, Hz (default 0.1,3.0)")
    p.add_argument("--without", default="", metavar="M,...", help="model sections to drop, e.g. LFPI,ROWEN")
    p.add_argument("--all", action="store_true", help="print every mode (default: the oscillatory ones)")
    p.set_defaults(func=cli_main)


def cli_main(args) -> int:
    """Handler of ``dgenv eig``: prints the mode table; returns 0, or 1 if a mode is unstable."""
    if args.top < 1:
        raise ValueError(f"--top: must be >= 1, got {args.top}")
    try:
        band = tuple(float(v) for v in args.band.split(","))
    except ValueError:
        band = ()
    if len(band) != 2 or not 0.0 <= band[0] < band[1]:
        raise ValueError(f"--band: expected LO,HI in Hz with 0 <= LO < HI, got {args.band!r}")
    without = tuple(m for m in args.without.split(",") if m)
    res = linearise(args.case, without=without)
    unstable = np.flatnonzero((res.eigenvalues.real > 0) & ~res.is_zero)
    print(f"{res.case}: {res.n} states, residual {res.residual:.2e} 1/s, {int(res.is_zero.sum())} zero mode(s), "
          f"{unstable.size} unstable; smallest damping in {band[0]:g}-{band[1]:g} Hz: "
          f"{res.min_damping(band):.4f}")
    if res.nonsmooth:
        print(f"warning: non-smooth at the operating point (limit reached): {', '.join(res.nonsmooth)}")
    only = None if args.all else res.modes(oscillatory=True)
    print(res.table(args.top, only))
    if args.csv:
        res.to_csv(args.csv, args.top)
        print(f"wrote {args.csv}")
    return 1 if unstable.size else 0
