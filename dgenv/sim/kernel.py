"""The compiled inner loop: network solution, device equations and RK4 steps for a batch.

Integration method: classical fixed-step fourth-order Runge-Kutta on the state equations,
with the network solved at every stage (a partitioned explicit scheme, as PST's
modified-Euler scheme but fourth order): exactly where it is linear, by chord and Newton
iterations on the load-bus voltages where ZIP loads draw constant current or power
(:func:`_solve_zip`; its scratch, with the last Jacobian's inverse, is kept per scenario by
the caller, :func:`work_arrays`). Limits: anti-windup states stop integrating
outward at a limit and are clamped after each step. Discrete events land exactly on their
times: a step that contains one is split there. Scenarios run in parallel (``prange``), each
with its own parameters, network conditions and event schedule.

Status codes per scenario: 0 running fine, 1 non-finite state (numerical divergence),
2 the rotor speed of a connected machine left ``[1 - omega_limit, 1 + omega_limit]`` (outside
the phasor models' validity), 3 stopped from outside (a GPSO guided-constraint violation,
``dgenv.baselines.gpso``). A disconnected machine feeds nothing into the network, so its
speed (a unit running up on its governor after a breaker opening) does not stop the scenario.
A stopped scenario is not integrated further; its later records are NaN.

A system runs on a copy of this module made for its model set (:mod:`dgenv.sim.kernels`: the
lines ``MODELS`` and ``ZIP_LOADS`` below are set in the copy); this module itself is the kernel of
every registered model. Functions called from compiled code only are compiled ``internal``
(without the wrappers for Python callers: less to compile).
"""

import math

import numba as nb
import numpy as np

from . import dispatch, layout as L
from .dispatch import OUT_COLUMNS
from .etd import etd_coefficients
from .jit import jit
from .models.loads import zip_injection, zip_injection_jacobian

ST_OK, ST_NONFINITE, ST_OVERSPEED, ST_GUIDED = 0, 1, 2, 3
_EPS_T = 1e-9
_NEWTON_STEP_TOL = 1e-5    # pu: a Newton update this small leaves an error ~ its square (< 1e-10)
_SOLVE_TOL = 1e-10         # pu: accepted error of a chord solution (estimated from the contraction)
_CHORD_MAX = 4             # chord updates tried before a fresh Jacobian
_CHORD_RHO = 0.25          # a contraction of successive chord updates worse than this: fresh Jacobian

MODELS = None  # model set of this kernel: None, every registered model; a tuple in a per-set copy
ZIP_LOADS = True  # whether this kernel solves ZIP loads (False in a per-set copy for a case without)
D = dispatch.for_models(MODELS)


@jit(inline="always")
def _solve_zip(z, vc, iinj, v, ng, nz, zsi, zsp, zscale, vmin, nw):
    """Add the ZIP-load injections: solve ``v_z = vc_z + Z_zg i_g + Z_zz i_z(v_z)`` for the
    ``nz`` load-bus voltages, then ``v = z @ iinj + vc`` at the ``ng`` machine buses (the only
    voltages the caller reads; bus records use ``iinj``).

    The unknowns are ``2 nz`` real values (the load current is not analytic in ``v``, see
    :func:`~dgenv.sim.models.loads.zip_injection_jacobian`); the start is the previous
    evaluation's load currents (kept in ``iinj``). Two phases:

    - chord iterations with the inverse of the last Newton Jacobian (kept in ``nw``, see
      :func:`zip_scratch`), accepted once the estimated remaining error
      ``|dv| rho / (1 - rho)`` (``rho`` the contraction of successive updates) is below
      ``_SOLVE_TOL``; abandoned after ``_CHORD_MAX`` updates or a contraction worse than
      ``_CHORD_RHO``;
    - otherwise Newton's method with a fresh Jacobian (inverted by Gauss-Jordan elimination
      with partial pivoting and kept for the next evaluation), stopped once an update is below
      ``_NEWTON_STEP_TOL`` (the error left is of order its square); at most 20 iterations.

    The caller invalidates the kept inverse (``nw[m, 0] = 0``, ``m = 2 nz``) whenever the
    network changes (an event); the Newton phase then rebuilds it.
    """
    m = 2 * nz
    o = ng + nz + ng                 # v[o:o + nz]: base (linear part of v_z); v[o + nz:o + 2 nz]: v_z
    for k in range(nz):
        acc = vc[ng + k]
        for b in range(ng):
            acc += z[ng + k, b] * iinj[b]
        v[o + k] = acc
        for b in range(nz):
            acc += z[ng + k, ng + b] * iinj[ng + b]
        v[o + nz + k] = acc                              # v_z, first guess
    done = False
    if nw[m, 0] > 0.0:
        prev = 0.0
        for it in range(_CHORD_MAX):
            for k in range(nz):
                iinj[ng + k] = zip_injection(v[o + nz + k], zsi[k] * zscale[k], zsp[k] * zscale[k], vmin)
            step = _zip_update(z, iinj, v, o, ng, nz, nw, m)
            if step < _SOLVE_TOL or (it > 0 and step < _CHORD_RHO * prev
                                     and step * step < _SOLVE_TOL * (prev - step)):
                done = True
                break
            if it > 0 and step >= _CHORD_RHO * prev:
                break
            prev = step
    if not done:
        for _ in range(20):
            for k in range(nz):
                ik, j11, j12, j21, j22 = zip_injection_jacobian(v[o + nz + k], zsi[k] * zscale[k], zsp[k] * zscale[k],
                                                                vmin)
                iinj[ng + k] = ik
                nw[2 * k, m + 1], nw[2 * k, m + 2], nw[2 * k + 1, m + 1], nw[2 * k + 1, m + 2] = j11, j12, j21, j22
            for k in range(nz):
                for b in range(nz):
                    zr, zi = z[ng + k, ng + b].real, z[ng + k, ng + b].imag
                    a11, a12 = nw[2 * b, m + 1], nw[2 * b, m + 2]
                    a21, a22 = nw[2 * b + 1, m + 1], nw[2 * b + 1, m + 2]
                    d = 1.0 if k == b else 0.0
                    nw[2 * k, 2 * b] = d - (zr * a11 - zi * a21)
                    nw[2 * k, 2 * b + 1] = -(zr * a12 - zi * a22)
                    nw[2 * k + 1, 2 * b] = -(zi * a11 + zr * a21)
                    nw[2 * k + 1, 2 * b + 1] = d - (zi * a12 + zr * a22)
            _invert(nw, m, m + 3)
            nw[m, 0] = 1.0
            if _zip_update(z, iinj, v, o, ng, nz, nw, m) < _NEWTON_STEP_TOL:
                break
    for k in range(nz):
        iinj[ng + k] = zip_injection(v[o + nz + k], zsi[k] * zscale[k], zsp[k] * zscale[k], vmin)
    for a in range(ng):
        acc = vc[a]
        for b in range(ng + nz):
            acc += z[a, b] * iinj[b]
        v[a] = acc


@jit(inline="always")
def _zip_update(z, iinj, v, o, ng, nz, nw, m):
    """One update ``v_z += -J^-1 (v_z - base - Z_zz i_z(v_z))`` with the inverse kept in ``nw``
    (columns ``m + 3 ...``); ``base`` and ``v_z`` are ``v[o:o + nz]`` and ``v[o + nz:o + 2 nz]``,
    the residual goes through column ``m``. Returns the update's largest real or imaginary
    component (pu)."""
    for k in range(nz):
        f = v[o + nz + k] - v[o + k]
        for b in range(nz):
            f -= z[ng + k, ng + b] * iinj[ng + b]
        nw[2 * k, m] = -f.real
        nw[2 * k + 1, m] = -f.imag
    step = 0.0
    q = m + 3
    for k in range(nz):
        dr = 0.0
        di = 0.0
        for c in range(m):
            dr += nw[2 * k, q + c] * nw[c, m]
            di += nw[2 * k + 1, q + c] * nw[c, m]
        v[o + nz + k] += complex(dr, di)
        step = max(step, abs(dr), abs(di))
    return step


@jit(inline="always")
def _invert(a, m, o):
    """Inverse of ``a[:m, :m]`` into ``a[:m, o:o + m]`` (Gauss-Jordan, partial pivoting; the
    left block is destroyed)."""
    for r in range(m):
        for c in range(m):
            a[r, o + c] = 1.0 if r == c else 0.0
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if p != c:
            for k in range(m):
                a[c, k], a[p, k] = a[p, k], a[c, k]
                a[c, o + k], a[p, o + k] = a[p, o + k], a[c, o + k]
        inv = 1.0 / a[c, c]
        for k in range(m):
            a[c, k] *= inv
            a[c, o + k] *= inv
        for r in range(m):
            if r != c:
                f = a[r, c]
                if f != 0.0:
                    for k in range(m):
                        a[r, k] -= f * a[c, k]
                        a[r, o + k] -= f * a[c, o + k]


def work_arrays(batch: int, ng: int, nz: int) -> tuple:
    """Per-scenario scratch of :func:`run_batch` for a case with ``ng`` machines and ``nz`` ZIP
    buses: the stacked :func:`zip_scratch` arrays, then ``w``, ``out`` and ``om0`` of
    :func:`_advance_scenario`. The caller keeps them between calls (the ZIP solution starts from the
    last one); zero a scenario's ``[0]`` and ``[2]`` rows to start it afresh."""
    ninj = ng + nz
    return (np.zeros((batch, ninj + ng), dtype=np.complex128),
            np.zeros((batch, ninj + ng + 2 * nz), dtype=np.complex128),
            np.zeros((batch, 2 * nz + 1, 4 * nz + 3)),
            np.zeros((batch, 6, ng, max(L.NSTATE, 10))),      # w[5][:, :10] holds the ETD scratch
            np.zeros((batch, ng, OUT_COLUMNS)),
            np.zeros((batch, ng)))


@jit
def zip_scratch(ng, ninj, nz):
    """Scratch for :func:`_evaluate` of a case with ``ng`` machines, ``ninj = ng + nz`` network
    injections and ``nz`` ZIP buses: ``(iinj, v, nw)``.

    ``iinj``, ``v``: complex, ``ninj`` network entries, then ``ng`` slots (machine EMFs and
    frame rotations) and, in ``v``, ``2 nz`` more (the ZIP solution's base and load voltages).
    ``nw``: float ``(2 nz + 1, 4 nz + 3)``: the ZIP Jacobian (``m = 2 nz`` columns), the
    right-hand side, the 2x2 load derivatives, and the Jacobian's inverse; ``nw[m, 0]`` is 1
    while the inverse is valid.
    """
    iinj = np.zeros(ninj + ng, dtype=np.complex128)
    v = np.zeros(ninj + ng + 2 * nz, dtype=np.complex128)
    nw = np.zeros((2 * nz + 1, 4 * nz + 3))
    return iinj, v, nw


@jit(inline="always")
def _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, nw, out):
    """State derivatives ``dx`` of one scenario. ``out[g] = (vt, pe, omega, qe, id, iq, te)``: the
    first four for recording, all seven for the device equations.

    ``iinj``, ``v``, ``nw``: scratch from :func:`zip_scratch` (``iinj`` carries the load
    currents from one evaluation to the next as the ZIP solution's start, ``nw`` the kept
    Jacobian factors).
    """
    _network_and_derivatives(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, nw, out)


@jit(inline="always")
def _outputs(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, iinj, v, nw, out):
    """The network solution and ``out`` of :func:`_evaluate` without the state derivatives (a
    record at the end of a call, whose derivatives the next call evaluates afresh)."""
    _network_and_derivatives(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, x[:0], iinj, v, nw, out)


@jit(inline="always")
def _solve_linear(z, vc, iinj, v, ng):
    """Machine-bus voltages ``v[:ng] = vc + z @ iinj[:ng]`` of a network without ZIP loads."""
    for a in range(ng):
        acc = vc[a]
        for b in range(ng):
            acc += z[a, b] * iinj[b]
        v[a] = acc


@jit(internal=True)
def _network_and_derivatives(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, nw, out):
    """:func:`_evaluate`; given a ``dx`` without rows (:func:`_outputs`), only the network
    solution and ``out``. Compiled once for both callers, with one signature (inlined into
    each, or with a literal flag argument, its device equations were compiled twice: a third of
    a cold start's compile time)."""
    ng = x.shape[0]
    derivs = dx.shape[0] == ng
    nz = zsi.shape[0]
    e0 = ng + nz                      # v[e0 + g]: EMF of machine g; iinj[e0 + g]: its frame rotation
    for g in range(ng):
        e, rot = D.machine_emf(x, g, mp)
        v[e0 + g] = e
        iinj[e0 + g] = rot
        iinj[g] = e * complex(mp[g, L.M_YNR], mp[g, L.M_YNI]) if gon[g] > 0.0 else 0.0
    if ZIP_LOADS:                       # a compile-time constant: the solver's code is left out without
        if nz > 0:
            _solve_zip(z, vc, iinj, v, ng, nz, zsi, zsp, zscale, vmin, nw)
        else:
            _solve_linear(z, vc, iinj, v, ng)
    else:
        _solve_linear(z, vc, iinj, v, ng)
    for g in range(ng):
        ra = mp[g, L.M_RA]
        if gon[g] > 0.0:
            vg = v[g]
            ig = iinj[g] - vg * complex(mp[g, L.M_YNR], mp[g, L.M_YNI])
        else:
            vg = v[e0 + g]
            ig = 0.0j
        rot = iinj[e0 + g]
        vdq = vg * rot
        idq = ig * rot
        id_, iq = idq.real, idq.imag
        te = (vdq.imag + ra * iq) * iq + (vdq.real + ra * id_) * id_
        vt = math.sqrt(vg.real * vg.real + vg.imag * vg.imag)
        sg = vg * ig.conjugate()
        pe = sg.real
        omega = x[g, L.X_OMEGA]
        out[g, 0] = vt
        out[g, 1] = pe
        out[g, 2] = omega
        out[g, 3] = sg.imag
        out[g, 4] = id_
        out[g, 5] = iq
        out[g, 6] = te
    if derivs:
        D.derivatives(x, dx, mp, ep, pp, gp, gon, out)


@jit(internal=True)
def _clamp(x, ep, gp):
    for g in range(x.shape[0]):
        D.clamp(x, g, ep, gp)


@jit(internal=True)
def _rk4(x, h, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, w, iinj, v, nw, out):
    """One RK4 step of length ``h`` in place, ``w[0]`` already holding ``f(x)``.

    ``w`` is (6, ng, NSTATE) scratch. A state a model integrates exponentially (its decay rate
    ``lam = D.exponential_rate(gp, g) >= 0``, e.g. the LFPI's integrator with its anti-windup
    rate) takes the exponential (Cox-Matthews ETDRK4) version of the same four stages with
    ``-lam`` as its linear part (:func:`dgenv.sim.etd.etd_coefficients`); all other states take
    classical RK4, to which ETDRK4 reduces where the linear part is zero.
    """
    k1, k2, k3, k4, xt, sc = w[0], w[1], w[2], w[3], w[4], w[5]
    ng, ns = x.shape
    hh = 0.5 * h
    xi_k = D.EXPONENTIAL_STATE
    for g in range(ng):
        for k in range(ns):
            xt[g, k] = x[g, k] + hh * k1[g, k]
        lam = D.exponential_rate(gp, g)
        if lam >= 0.0:
            e1, q, f1, f2, f3 = etd_coefficients(-lam * h, h)
            sc[g, 0], sc[g, 1], sc[g, 2], sc[g, 3], sc[g, 4] = e1, q, f1, f2, f3
            sc[g, 5] = k1[g, xi_k] + lam * x[g, xi_k]                       # N(u)
            xt[g, xi_k] = math.sqrt(e1) * x[g, xi_k] + q * sc[g, 5]        # a
            sc[g, 6] = xt[g, xi_k]
    _evaluate(xt, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, k2, iinj, v, nw, out)
    for g in range(ng):
        for k in range(ns):
            xt[g, k] = x[g, k] + hh * k2[g, k]
        lam = D.exponential_rate(gp, g)
        if lam >= 0.0:
            sc[g, 7] = k2[g, xi_k] + lam * sc[g, 6]                         # N(a)
            xt[g, xi_k] = math.sqrt(sc[g, 0]) * x[g, xi_k] + sc[g, 1] * sc[g, 7]    # b
            sc[g, 8] = xt[g, xi_k]
    _evaluate(xt, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, k3, iinj, v, nw, out)
    for g in range(ng):
        for k in range(ns):
            xt[g, k] = x[g, k] + h * k3[g, k]
        lam = D.exponential_rate(gp, g)
        if lam >= 0.0:
            sc[g, 9] = k3[g, xi_k] + lam * sc[g, 8]                         # N(b)
            xt[g, xi_k] = math.sqrt(sc[g, 0]) * sc[g, 6] + sc[g, 1] * (2.0 * sc[g, 9] - sc[g, 5])   # c
    _evaluate(xt, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, k4, iinj, v, nw, out)
    h6 = h / 6.0
    for g in range(ng):
        xi_new = 0.0
        lam = D.exponential_rate(gp, g)
        exponential = lam >= 0.0
        if exponential:
            nc = k4[g, xi_k] + lam * xt[g, xi_k]                             # N(c)
            xi_new = sc[g, 0] * x[g, xi_k] + h * (sc[g, 2] * sc[g, 5] + 2.0 * sc[g, 3] * (sc[g, 7] + sc[g, 9])
                                                   + sc[g, 4] * nc)
        for k in range(ns):
            x[g, k] += h6 * (k1[g, k] + 2.0 * k2[g, k] + 2.0 * k3[g, k] + k4[g, k])
        if exponential:
            x[g, xi_k] = xi_new
    _clamp(x, ep, gp)


_DBL_MAX = 1.7976931348623157e308


@jit(inline="always")
def _overspeed(x, mp, gon, g, omega_limit):
    """Whether slot ``g`` is a connected, speed-guarded machine outside ``1 +- omega_limit``."""
    return D.speed_guarded(mp, g) and gon[g] > 0.0 and abs(x[g, L.X_OMEGA] - 1.0) > omega_limit


@jit(internal=True)
def _status(x, mp, gon, omega_limit):
    """The scenario's status after a step: the first slot (in slot order) with a non-finite
    state or a guarded speed outside ``1 +- omega_limit`` decides it. The common case, every
    state finite, is found by a count without branches, which LLVM vectorises (a branch per
    state: 237-254 ns per RK4 stage of the serial kernel against 229-234 ns, ``ieee37_3mt``
    without prime movers, 2026-12-21); only then is the order looked at."""
    bad = 0
    for g in range(x.shape[0]):
        for k in range(x.shape[1]):
            bad += not abs(x[g, k]) <= _DBL_MAX          # NaN and +-inf fail the comparison
    for g in range(x.shape[0]):
        if bad:
            for k in range(x.shape[1]):
                if not math.isfinite(x[g, k]):
                    return ST_NONFINITE
        if _overspeed(x, mp, gon, g, omega_limit):
            return ST_OVERSPEED
    return ST_OK


@jit(internal=True)
def _record(r, x, zo, vco, iinj, out, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus):
    """Record row ``r`` from an evaluation at ``x`` (its ``iinj`` and ``out``)."""
    for g in range(x.shape[0]):
        rec_delta[r, g] = x[g, L.X_DELTA]
        rec_omega[r, g] = out[g, 2]
        rec_vt[r, g] = out[g, 0]
        rec_pe[r, g] = out[g, 1]
        rec_qe[r, g] = out[g, 3]
    nbus = rec_vbus.shape[1]
    ninj = zo.shape[1]
    for i in range(nbus):
        acc = vco[i]
        for a in range(ninj):
            acc += zo[i, a] * iinj[a]
        rec_vbus[r, i] = acc


@jit(internal=True)
def _nan_rows(r0, r1, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus):
    """Rows ``r0 .. r1 - 1`` of a scenario's records set to NaN (plain loops: a broadcasting
    assignment compiles numba's shape checks at every use)."""
    for r in range(r0, r1):
        for g in range(rec_delta.shape[1]):
            rec_delta[r, g] = np.nan
            rec_omega[r, g] = np.nan
            rec_vt[r, g] = np.nan
            rec_pe[r, g] = np.nan
            rec_qe[r, g] = np.nan
        for i in range(rec_vbus.shape[1]):
            rec_vbus[r, i] = complex(np.nan, np.nan)


@jit(internal=True)
def _advance_scenario(b, clock, state, sched, net, rec, result, work):
    """The body shared by :func:`run_batch` and :func:`run_serial`: integrate scenario ``b`` of
    the batch (the grouped arrays of :func:`run_batch`) over ``nsteps`` steps and write back its
    network condition, status and stop time. A scenario that is not running gets its last
    switching state and NaN records.

    The first RK4 stage of each step is the evaluation at the step's start; records at a
    step boundary reuse it, and only the final record needs an evaluation of its own (the
    network and outputs, without the derivatives). The ZIP solution starts from the scenario's
    last one (its scratch in ``work``). The scenario is running at the start; it stops
    (status != 0, NaN records from then on) when its state diverges. The batch arrays are
    passed whole and sliced here (one compiled level: each level re-optimises the code it calls).
    """
    step0, h, nsteps, rec_every, vmin, omega_limit, rec0 = clock
    xs, mps, eps, pps, gps, curs = state
    sw_ts, sw_ss, nsws = sched
    jaccs, status, t_stops = result
    if status[b] != ST_OK:
        if nsws[b] > 0:
            curs[b] = sw_ss[b, nsws[b] - 1]
        _nan_rows(rec0, min(rec[0].shape[1], rec0 + nsteps // rec_every), rec[0][b], rec[1][b], rec[2][b], rec[3][b],
                  rec[4][b], rec[5][b])
        return
    zpool, vcpool, zopool, vcopool, gonpool, zspool, zsipool, zsppool = net
    x, mp, ep, pp, gp, cur = xs[b], mps[b], eps[b], pps[b], gps[b], curs[b]
    sw_t, sw_s, nsw = sw_ts[b], sw_ss[b], nsws[b]
    rec_delta, rec_omega, rec_vt, rec_pe, rec_qe = rec[0][b], rec[1][b], rec[2][b], rec[3][b], rec[4][b]
    rec_vbus, jacc = rec[5][b], jaccs[b]
    iinj, v, nw, w, out, om0 = work[0][b], work[1][b], work[2][b], work[3][b], work[4][b], work[5][b]
    ng = x.shape[0]
    nz = zsipool.shape[1]
    p = 0
    st = ST_OK
    nrec = rec_delta.shape[0]
    r = rec0
    t_stop = -1.0
    # the network in force (views taken once per switching: each view costs a reference count)
    z, vc, gon, zs, zo, vco = zpool[cur], vcpool[cur], gonpool[cur], zspool[cur], zopool[cur], vcopool[cur]
    zsi, zsp = zsipool[cur], zsppool[cur]
    dx0 = w[0]
    for k in range(nsteps + 1):
        t = (step0 + k) * h
        if p < nsw and sw_t[p] <= t + _EPS_T:
            while p < nsw and sw_t[p] <= t + _EPS_T:
                cur = sw_s[p]
                p += 1
            nw[2 * nz, 0] = 0.0          # the network changed: the kept ZIP inverse is stale
            z, vc, gon, zs, zo, vco = zpool[cur], vcpool[cur], gonpool[cur], zspool[cur], zopool[cur], vcopool[cur]
            zsi, zsp = zsipool[cur], zsppool[cur]
        due = k > 0 and k % rec_every == 0 and r < nrec
        if st != ST_OK:
            if due:
                _nan_rows(r, r + 1, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus)
                r += 1
            continue
        if k == nsteps:                  # the last record: outputs only, no derivatives
            _outputs(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zs, vmin, iinj, v, nw, out)
            if due:
                _record(r, x, zo, vco, iinj, out, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus)
            break
        _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zs, vmin, dx0, iinj, v, nw, out)
        if due:
            _record(r, x, zo, vco, iinj, out, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus)
            r += 1
        t_end = (step0 + k + 1) * h
        ta = t
        for g in range(ng):
            om0[g] = x[g, L.X_OMEGA]
        while True:                      # sub-steps to each switching inside the step, then to its end
            switching = p < nsw and sw_t[p] < t_end - _EPS_T
            tb = sw_t[p] if switching else t_end
            _rk4(x, tb - ta, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zs, vmin, w, iinj, v, nw, out)
            if not switching:
                break
            ta = tb
            cur = sw_s[p]
            p += 1
            nw[2 * nz, 0] = 0.0
            z, vc, gon, zs, zo, vco = zpool[cur], vcpool[cur], gonpool[cur], zspool[cur], zopool[cur], vcopool[cur]
            zsi, zsp = zsipool[cur], zsppool[cur]
            _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zs, vmin, dx0, iinj, v, nw, out)
        for g in range(ng):
            d0 = om0[g] - 1.0
            d1 = x[g, L.X_OMEGA] - 1.0
            jacc[g] += 0.5 * h * (d0 * d0 + d1 * d1)
        st = _status(x, mp, gon, omega_limit)
        if st != ST_OK:
            t_stop = t_end
    curs[b] = cur
    if st != ST_OK:
        status[b] = st
        t_stops[b] = t_stop


@jit(parallel=True)
def run_batch(clock, state, sched, net, rec, result, work):
    """Advance every scenario ``b`` of the batch by ``nsteps`` steps of ``h`` from ``step0 * h``,
    the scenarios on numba's thread pool. The arguments, grouped (``B`` scenarios):

    - ``clock``: ``(step0, h, nsteps, rec_every, vmin, omega_limit, rec0)`` (the ZIP loads' voltage
      threshold ``vmin`` and the speed guard ride along as the call's scalars; ``rec0``: the first
      record row this call writes, the rows before it holding records kept from earlier calls);
    - ``state``: ``(x, mach, exc, pss, gov, cur)``: states ``(B, ng, NSTATE)``, parameter rows
      and the pool index of each scenario's network condition (updated);
    - ``sched``: ``(sw_t, sw_s, nsw)``: switching times, pool states after them, and counts;
    - ``net``: the pool, one row per network condition: ``(Zred, Vc, Zout, Vcout, gen_on,
      zip_scale, zip_si, zip_sp)``;
    - ``rec``: ``(delta, omega, vt, pe, qe, vbus)`` records ``(B, rows, .)``: rows ``rec0`` to
      ``rec0 + nsteps // rec_every - 1`` written;
    - ``result``: ``(j_speed, status, t_stop)``, updated;
    - ``work``: per-scenario scratch (:func:`work_arrays`), kept between calls.
    """
    step0, h, nsteps, rec_every, vmin, omega_limit, rec0 = clock
    x, mp, ep, pp, gp, cur = state
    sw_t, sw_s, nsw = sched
    z, vc, zo, vco, gon, zs, zsi, zsp = net
    rd, ro, rv, rp, rq, rb = rec
    jacc, status, t_stop = result
    w0, w1, w2, w3, w4, w5 = work
    # the parallel loop takes arrays and scalars only (numba's parfor lowering does not pass
    # tuples of arrays into its threads): the groups are rebuilt inside. The loop index is cast to
    # the serial loop's int64 (prange makes it uint64), so both call the same compiled body.
    for b in nb.prange(x.shape[0]):
        _advance_scenario(np.int64(b), (step0, h, nsteps, rec_every, vmin, omega_limit, rec0), (x, mp, ep, pp, gp, cur),
                          (sw_t, sw_s, nsw), (z, vc, zo, vco, gon, zs, zsi, zsp), (rd, ro, rv, rp, rq, rb),
                          (jacc, status, t_stop), (w0, w1, w2, w3, w4, w5))


@jit
def run_serial(clock, state, sched, net, rec, result, work):
    """:func:`run_batch` in the calling thread, one scenario after the other: same arguments and
    results; no thread pool is woken, which is faster for small batches and on a machine whose
    other cores are busy (``Simulator(parallel=False)``)."""
    for b in range(state[0].shape[0]):
        _advance_scenario(b, clock, state, sched, net, rec, result, work)


@jit
def derivatives_at(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin):
    """State derivatives of one scenario (for checks of the initialisation)."""
    dx = np.zeros_like(x)
    iinj, v, nw = zip_scratch(x.shape[0], z.shape[0], zsi.shape[0])
    out = np.zeros((x.shape[0], OUT_COLUMNS))
    _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, nw, out)
    return dx


@jit
def record_point(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, zo, vco,
                 rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus):
    """Record row 0 of the given arrays for one scenario at its present state."""
    ng = x.shape[0]
    dx = np.empty_like(x)
    iinj, v, nw = zip_scratch(ng, z.shape[0], zsi.shape[0])
    out = np.zeros((ng, OUT_COLUMNS))
    _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, nw, out)
    _record(0, x, zo, vco, iinj, out, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus)


@jit
def derivatives_many(xs, scen, cur, mp, ep, pp, gp, zpool, vcpool, gonpool, zspool, zsi, zsp, vmin, out):
    """``out[r] = f(xs[r])`` with the parameters of scenario ``scen[r]`` and network ``cur[r]``.

    ``xs``, ``out``: (R, ng, NSTATE); ``mp, ep, pp, gp``: (B, ng, .); pools as
    ``Simulator._stack``. Serial on purpose: at ~1 us per evaluation a thread pool costs more than it saves
    (the linearisation, ``dgenv.smallsignal``).
    """
    ng = xs.shape[1]
    ninj = zpool.shape[1]
    iinj, v, nw = zip_scratch(ng, ninj, zsi.shape[0])
    rec = np.zeros((ng, OUT_COLUMNS))
    for r in range(xs.shape[0]):
        b = scen[r]
        c = cur[r]
        for a in range(ninj + ng):
            iinj[a] = 0.0
        nw[2 * zsi.shape[0], 0] = 0.0     # every point from the same start, by Newton
        _evaluate(xs[r], mp[b], ep[b], pp[b], gp[b], zpool[c], vcpool[c], gonpool[c], zsi, zsp, zspool[c], vmin,
                  out[r], iinj, v, nw, rec)
