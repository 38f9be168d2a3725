"""Template of the nonlinear batch kernel (``engine='nonlinear'``): many 1-link systems under
the coupling law, fixed-step RK4 at the controller rate.

Compiled once per model structure: :func:`fsms.control.batch.nonlinear.kernel_source`
writes the structure's sizes (``N`` coordinates, ``NM`` modes) and its mass matrix
``mm_w`` and velocity terms ``vt_w`` in flat form, then this file's text, unchanged, into
one module that :func:`fsms.jit.modules.load_generated` loads.  Imported on its own (lint,
tests) it has placeholders instead (:func:`fsms.jit.template.provided`).  Without numba the
same code runs as Python.

Per RK stage the law is evaluated on the *design* model in the acceleration form (eq. 19),
as ``CouplingDamping(form='acceleration', estimator='ideal').joint_command`` does; the
flexible coordinates of the *plant* follow ``M_ff qdd_f = -(M_fr qdd_r + h_f) - D qd_f -
K q_f``.  Only summary numbers leave the kernel (see :mod:`fsms.control.batch.engine`).
"""

import numpy as np

from fsms.control.batch.kernels.common import (
    dls_inverse_1,
    fit_add,
    fit_zeta,
    saturate,
    summary,
    torque_limit,
)
from fsms.jit import integrate, linalg
from fsms.jit.backend import njit
from fsms.jit.template import no_model, provided

# the structure (sizes) and the flat model functions of the generated part
N, NM = provided(globals(), {"N": 2, "NM": 1})
mm_w, vt_w = provided(globals(), dict.fromkeys(("mm_w", "vt_w"), no_model))

# fsms.jit's blocks, compiled inlined here: called through their signatures, each call
# with arrays as arguments pays reference counting (docs/decisions.md, TUNE3)
lu_factor, lu_apply, rk4_stage, rk4_combine = (
    njit(inline="always")(getattr(f, "py_func", f))
    for f in (linalg.lu_factor, linalg.lu_apply, integrate.rk4_stage, integrate.rk4_combine))

# the work array the model functions read (q, qd) and write (mass matrix, velocity terms)
W_QS = 0
W_QDS = N
W_M = 2 * N
W_HV = W_M + N * N
NW = W_HV + N
NX = 2 * N  # states


@njit(inline="always")
def _load_state(x, w):
    """q, qd of the state ``x`` into the model functions' work array ``w``."""
    for i in range(N):
        w[W_QS + i] = x[i]
        w[W_QDS + i] = x[N + i]


@njit(inline="always")
def _law(x, pc, wc, phc, lam, g, kh, qh):
    """The law's joint acceleration on the design model (CouplingDamping.joint_command,
    one link, the damped mode ``phc``)."""
    _load_state(x, wc)
    mm_w(pc, wc)
    vt_w(pc, wc)
    c = 0.0
    etad = 0.0
    phf = 0.0
    for k in range(NM):
        c += phc[k] * wc[W_M + (1 + k) * N]
        s = 0.0
        for j in range(NM):
            s += wc[W_M + (1 + k) * N + 1 + j] * x[N + 1 + j]
        etad += phc[k] * s
        phf += phc[k] * wc[W_HV + 1 + k]
    ci, P = dls_inverse_1(c, lam)
    return ci * (g * etad - phf) + P * (-(kh * kh) * (x[0] - qh) - 2.0 * kh * x[N])


@njit(inline="always")
def _plant(x, pp, wp, K, D, bb, A, piv, r, r1):
    """The plant's flexible accelerations ``qdd_f = r + r1 a`` for a joint acceleration
    ``a`` (``M_ff r = -(h_f + D qd + K q)_f``, ``M_ff r1 = -M_fr``) and the joint torque
    ``tau0 + taua a`` that realises it: returns (tau0, taua)."""
    _load_state(x, wp)
    mm_w(pp, wp)
    vt_w(pp, wp)
    for i in range(NM):
        v = -wp[W_HV + 1 + i]
        for j in range(N):
            v -= D[(1 + i) * N + j] * x[N + j] + K[(1 + i) * N + j] * x[j]
        r[i] = v
        r1[i] = -wp[W_M + (1 + i) * N]
        for j in range(NM):
            A[i, j] = wp[W_M + (1 + i) * N + 1 + j]
    lu_factor(A, piv, NM)  # M_ff is positive definite: never singular
    lu_apply(A, piv, r, NM)
    lu_apply(A, piv, r1, NM)
    tau0 = wp[W_HV]
    taua = wp[W_M]
    for j in range(NM):
        tau0 += wp[W_M + 1 + j] * r[j]
        taua += wp[W_M + 1 + j] * r1[j]
    for j in range(N):
        tau0 += D[j] * x[N + j] + K[j] * x[j]
    return tau0 / bb, taua / bb


@njit(inline="always")
def _rhs(x, dx, k0, pp, pc, K, D, bb, phc, lam, g, kh, qh, lim, dt, wp, wc, A, piv, r, r1):
    """dx/dt of one system into ``dx[k0:k0 + 2 N]``; returns the joint acceleration, its
    torque, and whether a limit changed the law's acceleration."""
    a = _law(x, pc, wc, phc, lam, g, kh, qh)
    tau0, taua = _plant(x, pp, wp, K, D, bb, A, piv, r, r1)
    u, tau = torque_limit(saturate(a, x[N], lim[0], lim[1], dt), tau0, taua, lim[2])
    for i in range(N):
        dx[k0 + i] = x[N + i]
    dx[k0 + N] = u
    for i in range(NM):
        dx[k0 + N + 1 + i] = r[i] + r1[i] * u
    return u, tau, u != a


@njit(inline="always")
def _mode_energy(x, php, w1, wp):
    """Energy of the plant's first locked mode (``wp`` holds its mass matrix at ``x``)."""
    eta = 0.0
    etad = 0.0
    for k in range(NM):
        s = 0.0
        sd = 0.0
        for j in range(NM):
            s += wp[W_M + (1 + k) * N + 1 + j] * x[1 + j]
            sd += wp[W_M + (1 + k) * N + 1 + j] * x[N + 1 + j]
        eta += php[k] * s
        etad += php[k] * sd
    return 0.5 * (etad * etad + w1 * w1 * eta * eta)


@njit(error_model="numpy")
def run_batch(draw, gains, PP, PC, KK, DD, BB, PHC, LAM, PHP, W1, X0, QH, kh, dt, nsteps,
              every, lim, out, rec):
    """Systems ``b`` (gain ``gains[b]`` on draw ``draw[b]``): metrics into ``out[b]``, the
    state of the first ``rec.shape[0]`` systems at every step into ``rec``."""
    nrec = rec.shape[0]
    for b in range(gains.shape[0]):
        d = draw[b]
        pp, pc, K, D, phc, php = PP[d], PC[d], KK[d], DD[d], PHC[d], PHP[d]
        bb, lam, w1, qh, g = BB[d], LAM[d], W1[d], QH[d], gains[b]
        wp = np.empty(NW)
        wc = np.empty(NW)
        A = np.empty((NM, NM))
        piv = np.empty(NM, np.int64)
        r = np.empty(NM)
        r1 = np.empty(NM)
        x = X0[d].copy()
        xs = x.copy()
        kk = np.empty(4 * NX)
        q0 = x[0]
        pj = pr = pa = pt = e0 = e1 = 0.0  # peaks; energy at start and end
        st = sy = stt = sty = ns = nsat = 0.0  # sums of the zeta fit; saturated samples
        fon = ok = 1.0
        n = 0
        s = 0
        # one call site of the right-hand side (the RK4 stages in a loop): one inlined copy
        while True:
            a, tau, sat = _rhs(xs, kk, s * NX, pp, pc, K, D, bb, phc, lam, g, kh, qh, lim, dt,
                               wp, wc, A, piv, r, r1)
            if s == 0:
                if b < nrec:
                    rec[b, n] = x
                if sat:
                    nsat += 1.0
                pj = max(pj, abs(x[0] - q0))
                pr = max(pr, abs(x[N]))
                pa = max(pa, abs(a))
                pt = max(pt, abs(tau))
                if n % every == 0 or n == nsteps:
                    e = _mode_energy(x, php, w1, wp)
                    if not (e < np.inf and abs(tau) < np.inf):
                        ok = 0.0
                        break
                    if n == 0:
                        e0 = e
                    e1 = e
                    st, sy, stt, sty, ns, fon = fit_add(st, sy, stt, sty, ns, fon, n * dt,
                                                        e, e0)
                if n == nsteps:
                    break
            if s < 3:  # the next stage's point
                rk4_stage(x, kk, s * NX, dt if s == 2 else 0.5 * dt, xs, NX)
                s += 1
            else:  # the step
                rk4_combine(x, kk, dt, NX)
                xs[:] = x
                s = 0
                n += 1
                if not np.isfinite(x[0] + x[N] + x[1] + x[N + 1]):
                    ok = 0.0
                    break
        summary(out[b], ok, fit_zeta(st, sy, stt, sty, ns, w1), e0, e1, pj, pr, pa, pt,
                nsat / (n + 1.0))
    return 0
