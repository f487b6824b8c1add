"""Particle swarm optimisation with constriction (dissertation section 3.4.2, Fig. 3.9,
eqs. 3.3-3.4; Appendix D ``psomax``; Clerc and Kennedy 2002).

``pso(objective, bounds, variant=...)`` MINIMISES ``J = objective(X)``. The objective scores the
whole swarm in one call: ``X`` has shape (n_particles, n_dims) in the units of ``bounds``, and it
returns ``J`` of shape (n_particles,), or ``(J, feasible)`` with a boolean mask of the same shape.
A particle is infeasible when the mask says so or when its J is NaN or +inf; an infeasible
particle scores J = +inf, so it never becomes a personal or global best. This is how Appendix D
treats a guided-constraint violation (its fitness 1e6/J is set to 0 when the simulation was cut
short; any feasible run has a fitness above 0). J = -inf raises ValueError.

Appendix D maximises a fitness (``val = 1e6/J``, J > 0) and keeps the larger value; maximising
a fitness g is minimising -g, and maximising 1e6/J is minimising J, so minimising J with strict
"<" comparisons reproduces its selections, ties included (the first particle wins, as with
MATLAB's ``find(...)(1)``).

Two variants share the constriction velocity update (eq. 3.3)
``v <- K [v + c1 r1 (pbest - x) + c2 r2 (gbest - x)]``, ``x <- x + v`` (eq. 3.4), with
``K = 2 / |2 - phi - sqrt(phi^2 - 4 phi)|``, ``phi = c1 + c2 > 4``:

``"appendix-d"`` follows the Appendix D code line by line: c1 = 2, c2 = 2.01, n = 50,
itermax = 50, countmax = 10 (Table 3.5); r1, r2 are two scalars drawn once per iteration for the
whole swarm; vk = (max - min of the initial positions)/n per dimension; initial velocities
uniform in [-vk, vk]; a new velocity component outside [-vk, vk] is rejected (the old one kept);
a new position component outside the bounds is rejected (the old one kept); the generation
counter t starts at 1 with the initial swarm and the loop runs while t < itermax, breaking when
the count m of iterations without a strictly better global best exceeds countmax (m > countmax,
i.e. after countmax + 1 such iterations).

``"modern"`` (the default) is the Clerc-Kennedy constriction PSO as commonly used now: c1 = c2 =
2.05 (K = 0.7298); r1, r2 drawn per particle and per dimension; velocities clamped (not rejected)
to [-vmax, vmax] with vmax = half the range per dimension (Eberhart and Shi 2000: Vmax = Xmax);
positions clipped to the bounds with the offending velocity component zeroed (``boundary="clip"``)
or reflected with the component reversed (``boundary="reflect"``); it stops when the global best
has not improved by more than ``ftol * max(1, |J_best|)`` for ``stall_iter`` iterations, or after
``max_iter`` generations. See docs/pso.md for why each difference matters.

Seeding (``initial``, both variants): the first ``k`` particles of the initial swarm are put at
given positions (e.g. the settings in force of a controller design, which are known to be
feasible); the other ``n_particles - k`` are drawn uniformly as without seeding. The random
stream is the same as without seeding (the whole swarm is drawn, then the first ``k`` rows are
replaced), so for one ``seed`` a seeded and an unseeded run start from the same positions but
those rows (and their velocities are drawn alike; Appendix D's vk follows the seeded positions).
The seeded positions are scored in the first objective call, so the result is never worse than
the best feasible seed (strict "<": a later particle must beat it).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm import tqdm

VARIANTS = ("modern", "appendix-d")
BOUNDARIES = ("clip", "reflect")
DEFAULTS = {
    "appendix-d": {"n_particles": 50, "max_iter": 50, "stall_iter": 10, "c1": 2.0, "c2": 2.01},
    "modern": {"n_particles": 50, "max_iter": 200, "stall_iter": 30, "c1": 2.05, "c2": 2.05},
}


def constriction(c1: float, c2: float) -> float:
    """Constriction factor K = 2/|2 - phi - sqrt(phi^2 - 4 phi)|, phi = c1 + c2 > 4
    (dissertation eq. 3.3; Clerc and Kennedy 2002, with kappa = 1)."""
    phi = c1 + c2
    if not phi > 4.0:
        raise ValueError(f"c1 + c2: constriction needs phi = c1 + c2 > 4, got {phi!r}")
    return 2.0 / abs(2.0 - phi - math.sqrt(phi * phi - 4.0 * phi))


@dataclass
class PSOResult:
    """Outcome of one PSO run.

    ``x``: best position found (units of ``bounds``), None when no particle was ever feasible;
    ``f``: its J (+inf when none was feasible); ``iterations``: swarm evaluations (generations),
    the initial swarm counted as 1, like Appendix D's t; ``evaluations``: objective values
    computed (n_particles per generation); ``calls``: objective calls (one per generation);
    ``infeasible_evaluations``: values that were infeasible; ``history``: best J after each
    generation; ``stop_reason``: "stall" (countmax / stall_iter reached) or "max_iter";
    ``seed``: the seed that reproduces the run; ``settings``: every setting used.
    """

    x: np.ndarray | None
    f: float
    feasible: bool
    iterations: int
    evaluations: int
    calls: int
    infeasible_evaluations: int
    history: np.ndarray
    stop_reason: str
    seed: int
    settings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-serialisable copy: arrays become lists, +inf becomes None."""
        out = asdict(self)
        out["x"] = None if self.x is None else [float(v) for v in self.x]
        out["f"] = _finite_or_none(self.f)
        out["history"] = [_finite_or_none(v) for v in self.history]
        out["settings"] = {k: ([float(x) for x in v] if isinstance(v, (list, tuple, np.ndarray)) else v)
                           for k, v in self.settings.items()}
        return out


def _finite_or_none(v):
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class _Swarm:
    x: np.ndarray
    v: np.ndarray
    p: np.ndarray
    pf: np.ndarray
    g: int
    gf: float
    g_x: np.ndarray


def _check_bounds(bounds) -> tuple:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"bounds: not an array of numbers ({exc})") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise ValueError(f"bounds: expected shape (n_dims, 2) of (min, max) rows, got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError("bounds: every min and max must be finite")
    if not np.all(b[:, 0] < b[:, 1]):
        bad = np.flatnonzero(~(b[:, 0] < b[:, 1])).tolist()
        raise ValueError(f"bounds: min must be < max in every row, not so in rows {bad}")
    return b[:, 0].copy(), b[:, 1].copy()


def _check_int(name: str, value, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
        raise ValueError(f"{name}: expected an integer >= {least}, got {value!r}")
    return int(value)


def _check_positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return float(value)


def _resolve_seed(seed) -> int:
    if seed is None:
        return int(np.random.SeedSequence().generate_state(1)[0])
    return _check_int("seed", seed, 0)


def _settings(variant, n_particles, max_iter, stall_iter, c1, c2, ftol, boundary) -> dict:
    if variant not in VARIANTS:
        raise ValueError(f"variant: expected one of {VARIANTS}, got {variant!r}")
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary: expected one of {BOUNDARIES}, got {boundary!r}")
    d = DEFAULTS[variant]
    s = {"variant": variant,
         "n_particles": _check_int("n_particles", d["n_particles"] if n_particles is None else n_particles, 2),
         "max_iter": _check_int("max_iter", d["max_iter"] if max_iter is None else max_iter, 1),
         "stall_iter": _check_int("stall_iter", d["stall_iter"] if stall_iter is None else stall_iter, 1),
         "c1": _check_positive("c1", d["c1"] if c1 is None else c1),
         "c2": _check_positive("c2", d["c2"] if c2 is None else c2)}
    s["K"] = constriction(s["c1"], s["c2"])
    if variant == "modern":
        s["ftol"] = _check_positive("ftol", ftol) if ftol != 0 else 0.0
        s["boundary"] = boundary
    return s


def _evaluate(objective, X: np.ndarray) -> tuple:
    """One call of the objective for the whole swarm; returns J with +inf where infeasible."""
    n = X.shape[0]
    out = objective(X.copy())
    feasible = np.ones(n, dtype=bool)
    if isinstance(out, tuple):
        if len(out) != 2:
            raise ValueError(f"objective: expected J or (J, feasible), got a tuple of {len(out)}")
        out, mask = out
        mask = np.asarray(mask)
        if mask.shape != (n,) or mask.dtype != bool:
            raise ValueError(f"objective: feasible must be a bool array of shape ({n},), "
                             f"got {mask.dtype} {mask.shape}")
        feasible &= mask
    try:
        J = np.asarray(out, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"objective: J is not numeric ({exc})") from None
    if J.shape != (n,):
        raise ValueError(f"objective: expected J of shape ({n},) for X of shape {X.shape}, got {J.shape}")
    if np.any(J == -np.inf):
        raise ValueError("objective: returned J = -inf")
    feasible &= np.isfinite(J)
    return np.where(feasible, J, np.inf), int(n - feasible.sum())


def _check_initial(initial, lo: np.ndarray, hi: np.ndarray, n_particles: int):
    """``initial`` as a float array of shape (k, n_dims), 1 <= k <= n_particles, finite and
    inside ``[lo, hi]`` (None stays None); a 1-D array of n_dims values is one position."""
    if initial is None:
        return None
    try:
        x0 = np.array(initial, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"initial: not an array of numbers ({exc})") from None
    d = lo.size
    if x0.ndim == 1 and x0.size == d:
        x0 = x0[None, :]
    if x0.ndim != 2 or x0.shape[1] != d or x0.shape[0] < 1:
        raise ValueError(f"initial: expected shape (k, {d}) with k >= 1 positions of {d} dimensions, got {x0.shape}")
    if x0.shape[0] > n_particles:
        raise ValueError(f"initial: {x0.shape[0]} positions for a swarm of n_particles = {n_particles}")
    if not np.all(np.isfinite(x0)):
        rows = sorted(set(np.argwhere(~np.isfinite(x0))[:, 0].tolist()))
        raise ValueError(f"initial: positions must be finite, not so in rows {rows}")
    out = (x0 < lo) | (x0 > hi)
    if out.any():
        r, c = (int(v) for v in np.argwhere(out)[0])
        raise ValueError(f"initial: row {r}, dimension {c}: {float(x0[r, c])!r} is outside the bounds "
                         f"[{float(lo[c])!r}, {float(hi[c])!r}] ({int(out.any(axis=1).sum())} row(s) outside)")
    return x0


def _init_swarm(rng, lo, hi, s, initial=None) -> tuple:
    """Initial positions uniform in the bounds, the first ``len(initial)`` replaced by
    ``initial``; velocities uniform in [-vk, vk] (Appendix D, vk from the positions after
    seeding) or [-vmax, vmax] (modern). Returns (x, v, velocity limit per dimension)."""
    n, d = s["n_particles"], lo.size
    x = lo + (hi - lo) * rng.random((n, d))
    if initial is not None:
        x[:len(initial)] = initial
    if s["variant"] == "appendix-d":
        vlim = (x.max(axis=0) - x.min(axis=0)) / n
    else:
        vlim = (hi - lo) / 2.0
    v = -vlim + 2.0 * vlim * rng.random((n, d))
    return x, v, vlim


def _step_appendix_d(sw: _Swarm, rng, lo, hi, vk, s) -> None:
    """Appendix D update: scalar r1, r2 per iteration; out-of-range velocity or position
    components are rejected (the old value is kept)."""
    r1, r2 = rng.random(2)
    v_new = s["K"] * (sw.v + s["c1"] * r1 * (sw.p - sw.x) + s["c2"] * r2 * (sw.g_x - sw.x))
    sw.v = np.where((v_new >= -vk) & (v_new <= vk), v_new, sw.v)
    x_new = sw.x + sw.v
    sw.x = np.where((x_new >= lo) & (x_new <= hi), x_new, sw.x)


def _step_modern(sw: _Swarm, rng, lo, hi, vmax, s) -> None:
    """Clerc-Kennedy update: r1, r2 per particle and dimension; velocity clamped to
    [-vmax, vmax]; positions clipped (velocity zeroed) or reflected (velocity reversed)."""
    r1, r2 = rng.random((2,) + sw.x.shape)
    v = s["K"] * (sw.v + s["c1"] * r1 * (sw.p - sw.x) + s["c2"] * r2 * (sw.g_x - sw.x))
    v = np.clip(v, -vmax, vmax)
    x = sw.x + v
    out = (x < lo) | (x > hi)
    if s["boundary"] == "clip":
        x = np.clip(x, lo, hi)
        v = np.where(out, 0.0, v)
    else:
        x = _reflect(x, lo, hi)
        v = np.where(out, -v, v)
    sw.x, sw.v = x, v


def _reflect(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Mirror positions back into [lo, hi] (folding repeatedly for far overshoots)."""
    width = hi - lo
    y = np.mod(x - lo, 2.0 * width)
    return lo + np.where(y > width, 2.0 * width - y, y)


def _update_bests(sw: _Swarm, J: np.ndarray, s: dict) -> bool:
    """Personal bests (strict <), then the global best; True if the global best improved
    (for the modern variant: by more than ftol * max(1, |J_best|))."""
    better = J < sw.pf
    sw.p[better] = sw.x[better]
    sw.pf[better] = J[better]
    i = int(np.argmin(sw.pf))
    if not sw.pf[i] < sw.gf:
        return False
    margin = s.get("ftol", 0.0) * max(1.0, abs(sw.gf)) if math.isfinite(sw.gf) else 0.0
    improved = sw.pf[i] < sw.gf - margin
    sw.g, sw.gf, sw.g_x = i, float(sw.pf[i]), sw.p[i].copy()
    return improved


def _stop_reason(t: int, m: int, s: dict) -> str | None:
    """Appendix D: ``while t < tmax``, then ``if m > M break``; modern: m >= stall_iter."""
    if t >= s["max_iter"]:
        return "max_iter"
    limit = s["stall_iter"] + 1 if s["variant"] == "appendix-d" else s["stall_iter"]
    return "stall" if m >= limit else None


def pso(objective, bounds, *, variant: str = "modern", n_particles: int | None = None,
        max_iter: int | None = None, stall_iter: int | None = None, c1: float | None = None,
        c2: float | None = None, ftol: float = 1e-8, boundary: str = "clip", seed: int | None = None,
        progress: bool = False, initial=None) -> PSOResult:
    """Minimise ``objective`` over the box ``bounds`` by particle swarm optimisation.

    objective: ``f(X) -> J`` or ``(J, feasible)``, X of shape (n_particles, n_dims), called once
        per generation; NaN or +inf J, or feasible False, marks a particle infeasible.
    bounds: (n_dims, 2) rows of (min, max), finite, min < max, in the variables' units.
    variant: "modern" (default) or "appendix-d" (the dissertation's code; see module docstring).
    n_particles, max_iter, stall_iter, c1, c2: None takes the variant's defaults (``DEFAULTS``;
        for "appendix-d" n = 50, itermax = 50, countmax = 10, c1 = 2, c2 = 2.01, Table 3.5).
        max_iter counts generations including the initial swarm (Appendix D's tmax).
    ftol: modern only, relative improvement that resets the stall counter.
    boundary: modern only, "clip" or "reflect".
    seed: non-negative int for ``numpy.random.default_rng``; None draws one (kept in the result).
    progress: show a tqdm bar over generations.
    initial: None, or positions (k, n_dims) in the units of ``bounds`` (a 1-D array of n_dims
        values is one position), 1 <= k <= n_particles, finite and inside the bounds: particles
        0..k-1 of the initial swarm start there, the others are drawn as usual; the result is
        never worse than the best feasible one (see the module docstring).
    """
    if not callable(objective):
        raise ValueError("objective: must be callable as f(X) -> J")
    lo, hi = _check_bounds(bounds)
    s = _settings(variant, n_particles, max_iter, stall_iter, c1, c2, ftol, boundary)
    x_init = _check_initial(initial, lo, hi, s["n_particles"])
    s["n_initial"] = 0 if x_init is None else len(x_init)
    seed = _resolve_seed(seed)
    rng = np.random.default_rng(seed)
    x, v, vlim = _init_swarm(rng, lo, hi, s, x_init)
    s["vlim"] = vlim.tolist()
    J, n_bad = _evaluate(objective, x)
    g = int(np.argmin(J))
    sw = _Swarm(x=x, v=v, p=x.copy(), pf=J.copy(), g=g, gf=float(J[g]), g_x=x[g].copy())
    step = _step_appendix_d if variant == "appendix-d" else _step_modern
    history, t, m = [sw.gf], 1, 0
    bar = tqdm(total=s["max_iter"], initial=1, desc=f"PSO {variant}", disable=not progress, leave=False)
    reason = _stop_reason(t, m, s)
    while reason is None:
        step(sw, rng, lo, hi, vlim, s)
        J, bad = _evaluate(objective, sw.x)
        n_bad += bad
        m = 0 if _update_bests(sw, J, s) else m + 1
        t += 1
        history.append(sw.gf)
        bar.update(1)
        bar.set_postfix(best=f"{sw.gf:.6g}", stall=m)
        reason = _stop_reason(t, m, s)
    bar.close()
    feasible = math.isfinite(sw.gf)
    return PSOResult(x=sw.g_x.copy() if feasible else None, f=sw.gf, feasible=feasible, iterations=t,
                     evaluations=t * s["n_particles"], calls=t, infeasible_evaluations=n_bad,
                     history=np.asarray(history), stop_reason=reason, seed=seed, settings=s)
