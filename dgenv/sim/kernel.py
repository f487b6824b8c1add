"""The compiled inner loop: network solution, device equations and RK4 steps for a batch.

Integration method: classical fixed-step fourth-order Runge-Kutta on the state equations,
with the (linear) network solved exactly at every stage (a partitioned explicit scheme, as
PST's modified-Euler scheme but fourth order). Limits: anti-windup states stop integrating
outward at a limit and are clamped after each step. Discrete events land exactly on their
times: a step that contains one is split there. Scenarios run in parallel (``prange``), each
with its own parameters, network conditions and event schedule.

Status codes per scenario: 0 running fine, 1 non-finite state (numerical divergence),
2 the rotor speed of a connected machine left ``[1 - omega_limit, 1 + omega_limit]`` (outside
the phasor models' validity), 3 stopped from outside (a GPSO guided-constraint violation,
``dgenv.baselines.gpso``). A disconnected machine feeds nothing into the network, so its
speed (a unit running up on its governor after a breaker opening) does not stop the scenario.
A stopped scenario is not integrated further; its later records are NaN.
"""

import math

import numba as nb
import numpy as np

from . import layout as L
from .jit import jit
from .models import exst1, gast, genrou, ieeest, lfpi, motor3, rgov, rowen, sexs, sofc
from .models.loads import zip_injection_jacobian

ST_OK, ST_NONFINITE, ST_OVERSPEED, ST_GUIDED = 0, 1, 2, 3
_EPS_T = 1e-9
_NEWTON_STEP_TOL = 1e-5    # pu: a Newton update this small leaves a residual ~ its square (< 1e-10)


@jit(inline="always")
def _solve_zip(z, vc, iinj, v, ng, nz, zsi, zsp, zscale, vmin):
    """Add the ZIP-load injections: Newton's method on ``v_z = vc_z + Z_zg i_g + Z_zz i_z(v_z)``.

    The unknowns are the ``nz`` load-bus voltages (``2 nz`` real values; the load current is
    not analytic in ``v``, see :func:`~dgenv.sim.models.loads.zip_injection_jacobian`), the
    start is the previous evaluation's load currents (kept in ``iinj``), the linear systems are
    solved by Gaussian elimination with partial pivoting, and the iteration stops once a Newton
    update is below 1e-7 pu (the residual left is then of order its square, ~1e-14 pu; one
    iteration within a step, two or three after an event; at most 20). The machine-bus voltages
    then follow from ``v = z @ iinj + vc``.
    """
    n = ng + nz
    m = 2 * nz
    base = np.empty(nz, dtype=np.complex128)
    vz = np.empty(nz, dtype=np.complex128)
    jr = np.empty((nz, 4))
    jac = np.empty((m, m + 1))
    for k in range(nz):
        acc = vc[ng + k]
        for b in range(ng):
            acc += z[ng + k, b] * iinj[b]
        base[k] = acc
        for b in range(nz):
            acc += z[ng + k, ng + b] * iinj[ng + b]
        vz[k] = acc
    for _ in range(20):
        for k in range(nz):
            ik, j11, j12, j21, j22 = zip_injection_jacobian(vz[k], zsi[k] * zscale[k], zsp[k] * zscale[k], vmin)
            iinj[ng + k] = ik
            jr[k, 0], jr[k, 1], jr[k, 2], jr[k, 3] = j11, j12, j21, j22
        for k in range(nz):
            f = vz[k] - base[k]
            for b in range(nz):
                f -= z[ng + k, ng + b] * iinj[ng + b]
            jac[2 * k, m] = -f.real
            jac[2 * k + 1, m] = -f.imag
            for b in range(nz):
                zr, zi = z[ng + k, ng + b].real, z[ng + k, ng + b].imag
                d = 1.0 if k == b else 0.0
                jac[2 * k, 2 * b] = d - (zr * jr[b, 0] - zi * jr[b, 2])
                jac[2 * k, 2 * b + 1] = -(zr * jr[b, 1] - zi * jr[b, 3])
                jac[2 * k + 1, 2 * b] = -(zi * jr[b, 0] + zr * jr[b, 2])
                jac[2 * k + 1, 2 * b + 1] = d - (zi * jr[b, 1] + zr * jr[b, 3])
        _gauss_solve(jac, m)
        step = 0.0
        for k in range(nz):
            dv = complex(jac[2 * k, m], jac[2 * k + 1, m])
            vz[k] += dv
            step = max(step, abs(dv))
        if step < _NEWTON_STEP_TOL:
            break
    for k in range(nz):
        iinj[ng + k], _, _, _, _ = zip_injection_jacobian(vz[k], zsi[k] * zscale[k], zsp[k] * zscale[k], vmin)
    for a in range(n):
        acc = vc[a]
        for b in range(n):
            acc += z[a, b] * iinj[b]
        v[a] = acc


@jit(inline="always")
def _gauss_solve(a, m):
    """Solve ``a[:, :m] x = a[:, m]`` in place (partial pivoting); ``x`` is left in ``a[:, m]``."""
    for c in range(m):
        p = c
        for r in range(c + 1, m):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if p != c:
            for k in range(c, m + 1):
                a[c, k], a[p, k] = a[p, k], a[c, k]
        piv = a[c, c]
        for r in range(c + 1, m):
            f = a[r, c] / piv
            if f != 0.0:
                for k in range(c, m + 1):
                    a[r, k] -= f * a[c, k]
    for c in range(m - 1, -1, -1):
        acc = a[c, m]
        for k in range(c + 1, m):
            acc -= a[c, k] * a[k, m]
        a[c, m] = acc / a[c, c]


@jit
def _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, out):
    """State derivatives ``dx`` of one scenario. ``out[g] = (vt, pe, omega, qe)`` for recording.

    ``v`` and ``iinj`` hold ``ng + nz`` network entries followed by ``ng`` scratch slots
    (machine EMFs and frame rotations).
    """
    ng = x.shape[0]
    nz = zsi.shape[0]
    emf = v[ng + nz:]
    rots = iinj[ng + nz:]
    for g in range(ng):
        if mp[g, L.M_KIND] == L.MACH_SOFC:
            e, rot = sofc.internal_emf(x, g, mp)
        else:
            e, rot = genrou.internal_emf(x, g, mp)
        emf[g] = e
        rots[g] = rot
        iinj[g] = e * complex(mp[g, L.M_YNR], mp[g, L.M_YNI]) if gon[g] > 0.0 else 0.0
    if nz > 0:
        _solve_zip(z, vc, iinj, v, ng, nz, zsi, zsp, zscale, vmin)
    else:
        for a in range(ng):
            acc = vc[a]
            for b in range(ng):
                acc += z[a, b] * iinj[b]
            v[a] = acc
    for g in range(ng):
        ra = mp[g, L.M_RA]
        if gon[g] > 0.0:
            vg = v[g]
            ig = iinj[g] - vg * complex(mp[g, L.M_YNR], mp[g, L.M_YNI])
        else:
            vg = emf[g]
            ig = 0.0j
        rot = rots[g]
        vdq = vg * rot
        idq = ig * rot
        id_, iq = idq.real, idq.imag
        te = (vdq.imag + ra * iq) * iq + (vdq.real + ra * id_) * id_
        vt = abs(vg)
        sg = vg * ig.conjugate()
        pe = sg.real
        omega = x[g, L.X_OMEGA]
        out[g, 0] = vt
        out[g, 1] = pe
        out[g, 2] = omega
        out[g, 3] = sg.imag
        if mp[g, L.M_KIND] == L.MACH_MOTOR3:
            motor3.derivatives(x, dx, g, mp, id_, iq)
            for k in range(L.X_EXC, L.NSTATE):
                dx[g, k] = 0.0
            continue
        if mp[g, L.M_KIND] == L.MACH_SOFC:
            sofc.derivatives(x, dx, g, mp, pe, vt, gon[g] > 0.0)
            continue
        vs = ieeest.derivatives(x, dx, g, pp, omega, vt)
        etype = ep[g, L.E_TYPE]
        if etype == L.EXC_SEXS:
            vf = sexs.derivatives(x, dx, g, ep, vt, vs)
        elif etype == L.EXC_EXST1:
            ifd = genrou.field_current(x, g, mp, id_)
            vf = exst1.derivatives(x, dx, g, ep, vt, vs, ifd)
        else:
            vf = ep[g, L.E_VF0]
            for k in range(4):
                dx[g, L.X_EXC + k] = 0.0
        gtype = gp[g, L.G_TYPE]
        if gtype == L.GOV_GAST:
            tm = gast.derivatives(x, dx, g, gp, omega)
        elif gtype == L.GOV_ROWEN:
            if gp[g, L.G_PI_ON] > 0.0:
                if gon[g] > 0.0:
                    fd, dxi = lfpi.output(x[g, L.X_GOV + 4], g, gp, pe)
                else:
                    fd, dxi = lfpi.islanded_output(x[g, L.X_GOV + 4], g, gp, omega)
            elif gp[g, L.G_RG_ON] > 0.0:
                fd, dxi = rgov.output(x[g, L.X_GOV + 4], gp, g, omega)
            else:
                fd, dxi = gp[g, L.G_RW_FD0], 0.0
            tm = rowen.derivatives(x, dx, g, gp, omega, fd)
            dx[g, L.X_GOV + 4] = dxi
        else:
            tm = gp[g, L.G_TM0]
            for k in range(5):
                dx[g, L.X_GOV + k] = 0.0
        genrou.derivatives(x, dx, g, mp, id_, iq, te, vf, tm)


@jit
def _clamp(x, ep, gp):
    for g in range(x.shape[0]):
        if ep[g, L.E_TYPE] == L.EXC_SEXS:
            sexs.clamp(x, g, ep)
        if gp[g, L.G_TYPE] == L.GOV_GAST:
            gast.clamp(x, g, gp)


@jit
def _rk4(x, h, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, w, iinj, v, out):
    """One RK4 step of length ``h`` in place, ``w[0]`` already holding ``f(x)``.

    ``w`` is (6, ng, NSTATE) scratch. Every LFPI integrator state takes the exponential
    (Cox-Matthews ETDRK4) version of the same four stages with the anti-windup rate ``kw`` as
    its linear part (:func:`dgenv.sim.models.lfpi.etd_coefficients`); all other states take
    classical RK4, to which ETDRK4 reduces where the linear part is zero.
    """
    k1, k2, k3, k4, xt, sc = w[0], w[1], w[2], w[3], w[4], w[5]
    ng, ns = x.shape
    hh = 0.5 * h
    xi_k = L.X_GOV + 4
    for g in range(ng):
        for k in range(ns):
            xt[g, k] = x[g, k] + hh * k1[g, k]
        if gp[g, L.G_PI_ON] > 0.0:
            lam = gp[g, L.G_PI_KW]
            e1, q, f1, f2, f3 = lfpi.etd_coefficients(-lam * h, h)
            sc[g, 0], sc[g, 1], sc[g, 2], sc[g, 3], sc[g, 4] = e1, q, f1, f2, f3
            sc[g, 5] = k1[g, xi_k] + lam * x[g, xi_k]                       # N(u)
            xt[g, xi_k] = math.sqrt(e1) * x[g, xi_k] + q * sc[g, 5]        # a
            sc[g, 6] = xt[g, xi_k]
    _evaluate(xt, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, k2, iinj, v, out)
    for g in range(ng):
        for k in range(ns):
            xt[g, k] = x[g, k] + hh * k2[g, k]
        if gp[g, L.G_PI_ON] > 0.0:
            sc[g, 7] = k2[g, xi_k] + gp[g, L.G_PI_KW] * sc[g, 6]            # N(a)
            xt[g, xi_k] = math.sqrt(sc[g, 0]) * x[g, xi_k] + sc[g, 1] * sc[g, 7]    # b
            sc[g, 8] = xt[g, xi_k]
    _evaluate(xt, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, k3, iinj, v, out)
    for g in range(ng):
        for k in range(ns):
            xt[g, k] = x[g, k] + h * k3[g, k]
        if gp[g, L.G_PI_ON] > 0.0:
            sc[g, 9] = k3[g, xi_k] + gp[g, L.G_PI_KW] * sc[g, 8]            # N(b)
            xt[g, xi_k] = math.sqrt(sc[g, 0]) * sc[g, 6] + sc[g, 1] * (2.0 * sc[g, 9] - sc[g, 5])   # c
    _evaluate(xt, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, k4, iinj, v, out)
    h6 = h / 6.0
    for g in range(ng):
        xi_new = 0.0
        if gp[g, L.G_PI_ON] > 0.0:
            nc = k4[g, xi_k] + gp[g, L.G_PI_KW] * xt[g, xi_k]                # N(c)
            xi_new = sc[g, 0] * x[g, xi_k] + h * (sc[g, 2] * sc[g, 5] + 2.0 * sc[g, 3] * (sc[g, 7] + sc[g, 9])
                                                   + sc[g, 4] * nc)
        for k in range(ns):
            x[g, k] += h6 * (k1[g, k] + 2.0 * k2[g, k] + 2.0 * k3[g, k] + k4[g, k])
        if gp[g, L.G_PI_ON] > 0.0:
            x[g, xi_k] = xi_new
    _clamp(x, ep, gp)


@jit
def _status(x, mp, gon, omega_limit):
    for g in range(x.shape[0]):
        for k in range(x.shape[1]):
            if not math.isfinite(x[g, k]):
                return ST_NONFINITE
        if mp[g, L.M_KIND] <= L.MACH_GENROU and gon[g] > 0.0 and abs(x[g, L.X_OMEGA] - 1.0) > omega_limit:
            return ST_OVERSPEED
    return ST_OK


@jit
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


@jit
def _run_one(x, step0, h, nsteps, rec_every, mp, ep, pp, gp, cur, sw_t, sw_s, nsw,
             zpool, vcpool, zopool, vcopool, gonpool, zspool, zsi, zsp, vmin, omega_limit,
             rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus, jacc, status):
    """Integrate one scenario over ``nsteps`` steps; returns ``(state_index, status, t_stop)``.

    The first RK4 stage of each step is the evaluation at the step's start; records at a
    step boundary reuse it, and only the final record needs an evaluation of its own.
    """
    ng = x.shape[0]
    w = np.empty((6, ng, x.shape[1]))      # NSTATE >= 10: w[5] holds the ETD scratch
    ninj = zpool.shape[1]
    iinj = np.zeros(ninj + ng, dtype=np.complex128)
    v = np.zeros(ninj + ng, dtype=np.complex128)
    out = np.zeros((ng, 4))
    om0 = np.empty(ng)
    p = 0
    st = status
    nrec = rec_delta.shape[0]
    r = 0
    t_stop = -1.0
    for k in range(nsteps + 1):
        t = (step0 + k) * h
        while p < nsw and sw_t[p] <= t + _EPS_T:
            cur = sw_s[p]
            p += 1
        due = k > 0 and k % rec_every == 0 and r < nrec
        if st != ST_OK:
            if due:
                rec_delta[r, :] = np.nan
                rec_omega[r, :] = np.nan
                rec_vt[r, :] = np.nan
                rec_pe[r, :] = np.nan
                rec_qe[r, :] = np.nan
                rec_vbus[r, :] = np.nan
                r += 1
            continue
        _evaluate(x, mp, ep, pp, gp, zpool[cur], vcpool[cur], gonpool[cur], zsi, zsp, zspool[cur], vmin,
                  w[0], iinj, v, out)
        if due:
            _record(r, x, zopool[cur], vcopool[cur], iinj, out, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus)
            r += 1
        if k == nsteps:
            break
        t_end = (step0 + k + 1) * h
        ta = t
        for g in range(ng):
            om0[g] = x[g, L.X_OMEGA]
        while p < nsw and sw_t[p] < t_end - _EPS_T:
            _rk4(x, sw_t[p] - ta, mp, ep, pp, gp, zpool[cur], vcpool[cur], gonpool[cur], zsi, zsp,
                 zspool[cur], vmin, w, iinj, v, out)
            ta = sw_t[p]
            cur = sw_s[p]
            p += 1
            _evaluate(x, mp, ep, pp, gp, zpool[cur], vcpool[cur], gonpool[cur], zsi, zsp, zspool[cur], vmin,
                      w[0], iinj, v, out)
        _rk4(x, t_end - ta, mp, ep, pp, gp, zpool[cur], vcpool[cur], gonpool[cur], zsi, zsp,
             zspool[cur], vmin, w, iinj, v, out)
        for g in range(ng):
            d0 = om0[g] - 1.0
            d1 = x[g, L.X_OMEGA] - 1.0
            jacc[g] += 0.5 * h * (d0 * d0 + d1 * d1)
        st = _status(x, mp, gonpool[cur], omega_limit)
        if st != ST_OK:
            t_stop = t_end
    return cur, st, t_stop


@jit(parallel=True)
def run_batch(x, step0, h, nsteps, rec_every, mp, ep, pp, gp, cur, sw_t, sw_s, nsw,
              zpool, vcpool, zopool, vcopool, gonpool, zspool, zsi, zsp, vmin, omega_limit,
              rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus, jacc, status, t_stop):
    """Advance every scenario ``b`` of the batch by ``nsteps`` steps of ``h`` from ``step0*h``."""
    nbatch = x.shape[0]
    for b in nb.prange(nbatch):
        c, s, ts = _run_one(x[b], step0, h, nsteps, rec_every, mp[b], ep[b], pp[b], gp[b], cur[b],
                            sw_t[b], sw_s[b], nsw[b], zpool, vcpool, zopool, vcopool, gonpool, zspool,
                            zsi, zsp, vmin, omega_limit, rec_delta[b], rec_omega[b], rec_vt[b], rec_pe[b], rec_qe[b],
                            rec_vbus[b], jacc[b], status[b])
        cur[b] = c
        if status[b] == ST_OK and s != ST_OK:
            t_stop[b] = ts
        status[b] = s


@jit
def derivatives_at(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin):
    """State derivatives of one scenario (for checks of the initialisation)."""
    dx = np.zeros_like(x)
    ninj = z.shape[0]
    iinj = np.zeros(ninj + x.shape[0], dtype=np.complex128)
    v = np.zeros(ninj + x.shape[0], dtype=np.complex128)
    out = np.zeros((x.shape[0], 4))
    _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, out)
    return dx


@jit
def record_point(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, zo, vco,
                 rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus):
    """Record row 0 of the given arrays for one scenario at its present state."""
    ng = x.shape[0]
    dx = np.empty_like(x)
    iinj = np.zeros(z.shape[0] + ng, dtype=np.complex128)
    v = np.zeros(z.shape[0] + ng, dtype=np.complex128)
    out = np.zeros((ng, 4))
    _evaluate(x, mp, ep, pp, gp, z, vc, gon, zsi, zsp, zscale, vmin, dx, iinj, v, out)
    _record(0, x, zo, vco, iinj, out, rec_delta, rec_omega, rec_vt, rec_pe, rec_qe, rec_vbus)
