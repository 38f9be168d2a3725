"""Compiled building blocks of the batch kernels: a dense solve, a small matrix product, the
matrix exponential and the classical RK4 step as a stage machine.

Plain Python compiled by :func:`fsms.jit.backend.njit` (numba optional).  They know nothing
about the batch: any compiled kernel may import them (the generated modules do, and the
module loader hashes this file into theirs, so an edit here recompiles them).
"""

from __future__ import annotations

import numpy as np

from fsms.jit.backend import njit

__all__ = ["expm", "matmul", "rk4_next", "solve_spd"]


@njit(inline="always")
def solve_spd(A, R):
    """Solve ``A X = R`` in place (``R`` becomes ``X``, ``A`` its upper triangle) by Gaussian
    elimination without pivoting: for symmetric positive definite ``A`` (a mass matrix)
    the pivots stay positive.  ``A`` (n, n), ``R`` (n, k)."""
    n = A.shape[0]
    m = R.shape[1]
    for i in range(n):
        piv = A[i, i]
        for k in range(i + 1, n):
            f = A[k, i] / piv
            for j in range(i, n):
                A[k, j] -= f * A[i, j]
            for c in range(m):
                R[k, c] -= f * R[i, c]
    for i in range(n - 1, -1, -1):
        for c in range(m):
            v = R[i, c]
            for j in range(i + 1, n):
                v -= A[i, j] * R[j, c]
            R[i, c] = v / A[i, i]


@njit(inline="always")
def rk4_next(x, xs, k, s, dt):
    """One stage of the classical RK4 step of ``x`` by ``dt``, for kernels that evaluate the
    right-hand side at a single call site (stages in a loop: one inlined copy of it).

    Called once the slope ``k[s]`` at the point ``xs`` of stage ``s`` is known: sets ``xs``
    to the next stage's point and returns that stage's index; after the fourth stage it
    advances ``x`` by the step, sets ``xs = x`` and returns 0."""
    m = x.shape[0]
    if s == 3:
        for i in range(m):
            x[i] += dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
            xs[i] = x[i]
        return 0
    h = dt if s == 2 else 0.5 * dt
    for i in range(m):
        xs[i] = x[i] + h * k[s, i]
    return s + 1


@njit
def matmul(A, B, C):
    """``C = A B`` for square matrices of one size (no temporaries)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            v = 0.0
            for k in range(n):
                v += A[i, k] * B[k, j]
            C[i, j] = v


@njit
def expm(X):
    """exp(X) for the small matrices of the batch: balanced by powers of 2 (Parlett and
    Reinsch; exp(D^-1 X D) = D^-1 exp(X) D), scaled by 2^-s to ||.||_1 <= 1/4, a Taylor
    series of 13 terms (truncation below 1e-19 relative), squared s times."""
    n = X.shape[0]
    Y = X.copy()
    d = np.ones(n)
    for _ in range(10):
        done = True
        for i in range(n):
            c = 0.0
            r = 0.0
            for j in range(n):
                if j != i:
                    c += abs(Y[j, i])
                    r += abs(Y[i, j])
            if c == 0.0 or r == 0.0:
                continue
            tot = c + r
            f = 1.0
            while c < 0.5 * r:
                c *= 2.0
                r *= 0.5
                f *= 2.0
            while c >= 2.0 * r:
                c *= 0.5
                r *= 2.0
                f *= 0.5
            if c + r < 0.95 * tot:
                done = False
                d[i] *= f
                for j in range(n):
                    Y[j, i] *= f
                    Y[i, j] /= f
        if done:
            break
    nrm = 0.0
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(Y[i, j])
        nrm = max(nrm, c)
    sq = 0
    while nrm > 0.25 and sq < 1100:
        nrm *= 0.5
        sq += 1
    Y *= 0.5 ** sq
    E = np.eye(n)
    T = np.empty((n, n))
    for k in range(13, 0, -1):  # Horner: I + Y/1 (I + Y/2 (I + ...))
        matmul(Y, E, T)
        for i in range(n):
            for j in range(n):
                E[i, j] = T[i, j] / k + (1.0 if i == j else 0.0)
    for _ in range(sq):
        matmul(E, E, T)
        E[:, :] = T
    for i in range(n):
        for j in range(n):
            E[i, j] *= d[i] / d[j]
    return E
