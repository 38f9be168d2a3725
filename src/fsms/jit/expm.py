"""The matrix exponential of small dense matrices, compiled (numba optional).

Structure-independent: compiled once for all models, cached by numba with this file; any
kernel may call it (the linear batch kernel does, once per system).
"""

from __future__ import annotations

import numpy as np

from .backend import njit

__all__ = ["expm", "matmul"]


@njit(inline="always")
def matmul(A, B, C):
    """``C = A B`` for square matrices of one size (no temporaries)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            v = 0.0
            for k in range(n):
                v += A[i, k] * B[k, j]
            C[i, j] = v


@njit(signature="float64[:, ::1](float64[:, ::1])")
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
