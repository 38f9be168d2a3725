"""Template of the linear batch kernel (``engine='linear'`` and ``'linear-sampled'``).

Systems are stepped in blocks of ``L`` lanes side by side: a block lives in one flat work
array ``W[row * L + lane]`` (every row a matrix entry, state or accumulator, at compile-time
offsets, :func:`fsms.control.batch.kernels.layout.row_layout`), so the loops over lanes
vectorise across systems.  Compiled once per state size: :func:`fsms.control.batch.linear.
kernel_source` writes the sizes ``L`` (lanes), ``S`` (states) and the per-sample step of a
block with its matrices unrolled into scalars (``step``: the law's closed loop;
``step_torque``: the same, except that a torque-saturated lane steps the torque-driven
plant), then this file's text, unchanged.  Imported on its own it has placeholders
(:func:`fsms.jit.template.provided`).
"""

import numpy as np

from fsms.control.batch.kernels.common import fit_add, fit_zeta, summary
from fsms.control.batch.kernels.layout import LANES, row_layout
from fsms.jit.backend import njit
from fsms.jit.expm import expm
from fsms.jit.template import no_model, provided

# the sizes and the unrolled steps of the generated part
L, S = provided(globals(), {"L": LANES, "S": 4})
step, step_torque = provided(globals(), dict.fromkeys(("step", "step_torque"), no_model))

NM = S // 2 - 1
_ROWS = row_layout(S)
RAF, RB, RBF, RF, RT, RX, RQ = (_ROWS[k] for k in ("RAF", "RB", "RBF", "RF", "RT", "RX", "RQ"))
RTU, RW1, ROK, RNE, RE0, RE1 = (_ROWS[k] for k in ("RTU", "RW1", "ROK", "RNE", "RE0", "RE1"))
RFIT, RFON, RNS, RPK, NR = (_ROWS[k] for k in ("RFIT", "RFON", "RNS", "RPK", "NR"))


@njit(error_model="numpy")
def closed_loop_zoh(A, B, F0, F1, gains, draw, dt):
    """Per system b, the law ``F = F0 + g F1`` acting continuously on ``x' = A x + B a``:
    ``(Phi - Gam F, Gam)`` with ``Phi = exp((A + B F) dt)``, ``Gam = int_0^dt exp((A + B F)
    s) B ds`` (one exponential of the augmented matrix)."""
    nb = gains.shape[0]
    Ad = np.empty((nb, S, S))
    Bd = np.empty((nb, S))
    aug = np.zeros((S + 1, S + 1))
    for b in range(nb):
        d = draw[b]
        F = F0[d] + gains[b] * F1[d]
        for i in range(S):
            for j in range(S):
                aug[i, j] = (A[d, i, j] + B[d, i] * F[j]) * dt
            aug[i, S] = B[d, i] * dt
        E = expm(aug)
        for i in range(S):
            Bd[b, i] = E[i, S]
            for j in range(S):
                Ad[b, i, j] = E[i, j] - E[i, S] * F[j]
    return Ad, Bd


@njit(inline="always")
def _load_block(W, b0, nb, draw, mat, gains, AD, BD, AF, BF, F0, F1, TX, TU, EQ, W1, X0,
                nsteps):
    """The matrices and initial state of systems b0.. b0 + L - 1 (those < nb) into W."""
    for l in range(L):
        b = b0 + l
        if b < nb:
            d = draw[b]
            m = mat[b]
            for i in range(S):
                for j in range(S):
                    W[(i * S + j) * L + l] = AD[m, i, j]
                    W[(RAF + i * S + j) * L + l] = AF[d, i, j]
                W[(RB + i) * L + l] = BD[m, i]
                W[(RBF + i) * L + l] = BF[d, i]
                W[(RF + i) * L + l] = F0[d, i] + gains[b] * F1[d, i]
                W[(RT + i) * L + l] = TX[d, i]
                W[(RX + i) * L + l] = X0[d, i]
            for k in range(NM):
                W[(RQ + k) * L + l] = EQ[d, k]
            W[RTU * L + l] = TU[d]
            W[RW1 * L + l] = W1[d]
            W[ROK * L + l] = 1.0
            W[RFON * L + l] = 1.0
            W[RNE * L + l] = nsteps


@njit(inline="always")
def _energy_fit(W, n, t):
    """Energy of locked mode 1 of every lane into the zeta fit; a lane whose energy or
    state is no longer finite stops (its state frozen at zero)."""
    for l in range(L):
        eta = 0.0
        etad = 0.0
        xsum = 0.0
        for k in range(NM):
            eta += W[(RQ + k) * L + l] * W[(RX + 1 + k) * L + l]
            etad += W[(RQ + k) * L + l] * W[(RX + NM + 2 + k) * L + l]
        for i in range(S):
            xsum += W[(RX + i) * L + l]
        w1 = W[RW1 * L + l]
        e = 0.5 * (etad * etad + w1 * w1 * eta * eta)
        if W[ROK * L + l] > 0.0:
            if e < np.inf and abs(xsum) < np.inf:
                if n == 0:
                    W[RE0 * L + l] = e
                W[RE1 * L + l] = e
                (W[RFIT * L + l], W[(RFIT + 1) * L + l], W[(RFIT + 2) * L + l],
                 W[(RFIT + 3) * L + l], W[(RFIT + 4) * L + l],
                 W[RFON * L + l]) = fit_add(
                    W[RFIT * L + l], W[(RFIT + 1) * L + l], W[(RFIT + 2) * L + l],
                    W[(RFIT + 3) * L + l], W[(RFIT + 4) * L + l], W[RFON * L + l],
                    t, e, W[RE0 * L + l])
            else:
                W[ROK * L + l] = 0.0
                W[RNE * L + l] = n
                for i in range(S):
                    W[(RX + i) * L + l] = 0.0


@njit(error_model="numpy")
def run_linear(draw, mat, gains, AD, BD, AF, BF, F0, F1, TX, TU, EQ, W1, X0, QH, dt, nsteps,
               every, lim, out, rec):
    """Systems ``b``: ``x <- AD[mat[b]] x + BD[mat[b]] a`` with ``a`` the law ``F x``
    through the joint limits (torque-saturated: the torque-driven ``AF[d]``, ``BF[d]``);
    metrics into ``out[b]``, states of the first ``rec.shape[0]`` systems into ``rec``."""
    nb = gains.shape[0]
    nrec = rec.shape[0]
    rate, accel, tmax = lim[0], lim[1], lim[2]
    W = np.zeros(NR * L)
    for b0 in range(0, nb, L):
        W[:] = 0.0
        _load_block(W, b0, nb, draw, mat, gains, AD, BD, AF, BF, F0, F1, TX, TU, EQ, W1, X0,
                    nsteps)
        ce = 1
        for n in range(nsteps + 1):
            for bl in range(b0, min(b0 + L, nrec)):
                for i in range(S):
                    rec[bl, n, i] = W[(RX + i) * L + bl - b0]
                rec[bl, n, 0] += QH[draw[bl]]
            ce -= 1
            if ce == 0 or n == nsteps:
                ce = every
                _energy_fit(W, n, n * dt)
            if tmax < np.inf:  # a torque-saturated sample steps the torque-driven plant
                step_torque(W, rate, accel, dt, tmax)
            else:
                step(W, rate, accel, dt, tmax)
        for l in range(min(L, nb - b0)):
            f = RFIT * L + l
            summary(out[b0 + l], W[ROK * L + l],
                    fit_zeta(W[f], W[f + L], W[f + 2 * L], W[f + 3 * L], W[f + 4 * L],
                             W[RW1 * L + l]),
                    W[RE0 * L + l], W[RE1 * L + l], W[RPK * L + l], W[(RPK + 1) * L + l],
                    W[(RPK + 2) * L + l], W[(RPK + 3) * L + l],
                    W[RNS * L + l] / (W[RNE * L + l] + 1.0))
    return 0
