"""Zero-order-hold discretisation, once for fsms: the block matrix exponential.

For ``x' = A x + B u`` with ``u`` held over each sample of length ``dt``,
``exp([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]`` gives ``x_{k+1} = Ad x_k + Bd u_k`` exactly
(Van Loan 1978; what ``scipy.signal.cont2discrete(..., method='zoh')`` computes).  Stacks
of systems (leading axes) are discretised in one call.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ..errors import InputError

__all__ = ["zoh"]


def zoh(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)`` of ``x' = A x + B u`` with ``u`` held over samples of ``dt`` s.

    ``A`` is (..., n, n); ``B`` is (..., n, m), or (..., n) for one input (``Bd`` then has
    the same shape).  Leading axes are independent systems.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise InputError(f"A must be square (got shape {A.shape})")
    if not (dt > 0 and np.isfinite(dt)):
        raise InputError(f"dt must be > 0 (got {dt})")
    vector = B.ndim == A.ndim - 1
    if vector:
        B = B[..., None]
    n, m = A.shape[-1], B.shape[-1]
    if B.shape[:-1] != A.shape[:-1]:
        raise InputError(f"B has the wrong shape; expected {A.shape[:-1] + (m,)} "
                         f"instead of {B.shape}")
    blk = np.zeros(A.shape[:-2] + (n + m, n + m))
    blk[..., :n, :n] = A
    blk[..., :n, n:] = B
    E = expm(blk * dt)
    Ad, Bd = E[..., :n, :n], E[..., :n, n:]
    # contiguous copies: compiled kernels take them without a strided variant
    return np.ascontiguousarray(Ad), np.ascontiguousarray(Bd[..., 0] if vector else Bd)
