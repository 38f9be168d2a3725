"""Small dense linear solves for compiled kernels (no allocation, no LAPACK call).

The kernels solve systems of the model's size (2 to ~10) millions of times; at that size
these loops beat a LAPACK call and, written with offsets into one work array, they cost no
array views (reference counting) in numba.  Structure-independent: compiled once for all
models and cached by numba with this file.
"""

import math

from .backend import njit

__all__ = ["chol_solve", "lu_apply", "lu_factor", "lu_solve"]

_V = "float64[::1]"


@njit(signature=f"boolean({_V}, int64, int64, int64)")
def lu_solve(wk, a0, b0, n):
    """Solve A z = b in place (A at wk[a0:], row-major; b at wk[b0:]) by Gaussian
    elimination with partial pivoting.  False if A is singular."""
    for k in range(n):
        piv = k
        big = abs(wk[a0 + k * n + k])
        for i in range(k + 1, n):
            v = abs(wk[a0 + i * n + k])
            if v > big:
                big = v
                piv = i
        if big == 0.0:
            return False
        if piv != k:
            for j in range(n):
                tmp = wk[a0 + k * n + j]
                wk[a0 + k * n + j] = wk[a0 + piv * n + j]
                wk[a0 + piv * n + j] = tmp
            tmp = wk[b0 + k]
            wk[b0 + k] = wk[b0 + piv]
            wk[b0 + piv] = tmp
        inv = 1.0 / wk[a0 + k * n + k]
        wk[a0 + k * n + k] = inv
        for i in range(k + 1, n):
            f = wk[a0 + i * n + k] * inv
            if f != 0.0:
                for j in range(k + 1, n):
                    wk[a0 + i * n + j] -= f * wk[a0 + k * n + j]
                wk[b0 + i] -= f * wk[b0 + k]
    for i in range(n - 1, -1, -1):
        s = wk[b0 + i]
        for j in range(i + 1, n):
            s -= wk[a0 + i * n + j] * wk[b0 + j]
        wk[b0 + i] = s * wk[a0 + i * n + i]
    return True


@njit(signature=f"boolean({_V}, int64, int64, int64)")
def chol_solve(wk, m0, b0, n):
    """Solve M z = b in place for symmetric positive definite M (at wk[m0:]; Cholesky
    factor in the lower triangle, reciprocal pivots on the diagonal).  False if M is not
    positive definite."""
    for j in range(n):
        s = wk[m0 + j * n + j]
        for k in range(j):
            s -= wk[m0 + j * n + k] * wk[m0 + j * n + k]
        if not s > 0.0:
            return False
        inv = 1.0 / math.sqrt(s)
        wk[m0 + j * n + j] = inv
        for i in range(j + 1, n):
            s = wk[m0 + i * n + j]
            for k in range(j):
                s -= wk[m0 + i * n + k] * wk[m0 + j * n + k]
            wk[m0 + i * n + j] = s * inv
    for i in range(n):
        s = wk[b0 + i]
        for k in range(i):
            s -= wk[m0 + i * n + k] * wk[b0 + k]
        wk[b0 + i] = s * wk[m0 + i * n + i]
    for i in range(n - 1, -1, -1):
        s = wk[b0 + i]
        for k in range(i + 1, n):
            s -= wk[m0 + k * n + i] * wk[b0 + k]
        wk[b0 + i] = s * wk[m0 + i * n + i]
    return True


@njit(signature="boolean(float64[:, ::1], int64[::1], int64)")
def lu_factor(A, piv, n):
    """LU with partial pivoting in place (row swaps recorded in piv, reciprocal pivots on
    the diagonal); False if singular.  Solve with :func:`lu_apply`."""
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        piv[k] = p
        if big == 0.0:
            return False
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        A[k, k] = inv
        for i in range(k + 1, n):
            A[i, k] *= inv
            f = A[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
    return True


@njit(signature=f"void(float64[:, ::1], int64[::1], {_V}, int64)")
def lu_apply(A, piv, b, n):
    """Solve in place with the factors of :func:`lu_factor`."""
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= A[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s * A[i, i]
