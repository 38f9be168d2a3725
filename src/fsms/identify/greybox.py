"""Grey-box identification: physical parameters fitted jointly to several measured FRFs.

:func:`fit_greybox` takes any callable ``model(theta)`` that returns the model's frequency
responses for a parameter vector -- python-control systems (one per FRF output, or one
SIMO system whose outputs follow the FRFs' outputs), or callables ``f(s)`` -- and minimizes
``sum |G(i w) - H|**2 / sigma**2`` over all FRFs and outputs with bounds.  The covariance
``s**2 (J'J)^-1`` (finite-difference Jacobian in log-parameters for positive parameters)
gives intervals on every parameter; strongly correlated pairs are warned about.  The
fsms-model-backed wrapper (beam stiffness, servo gains, sensor gains from ``fsms.params``)
is :func:`fsms.identify.physical.fit_physical`, which shares the helpers below.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import norm

from .._deprecation import renamed_band
from ..errors import InputError
from .frf import FRF

__all__ = ["GreyBoxFit", "fit_greybox"]


@dataclass(frozen=True)
class GreyBoxFit:
    """Fitted physical parameters with standard deviations and intervals at ``level``."""

    names: tuple[str, ...]
    params: np.ndarray
    std: np.ndarray
    cov: np.ndarray
    level: float
    fit_percent: tuple[float, ...]
    chi2_reduced: float
    converged: bool
    nfev: int

    @property
    def ci(self) -> np.ndarray:
        z = float(norm.ppf(0.5 + self.level / 2))
        return np.column_stack([self.params - z * self.std, self.params + z * self.std])

    def as_dict(self) -> dict:
        """Per parameter: value, std and interval (the ``params`` part of :meth:`to_dict`)."""
        return {n: {"value": float(v), "std": float(s), "ci": [float(a), float(b)]}
                for n, v, s, (a, b) in zip(self.names, self.params, self.std, self.ci)}

    def to_dict(self) -> dict:
        return {"params": self.as_dict(), "cov": self.cov.tolist(), "level": self.level,
                "fit_percent": list(self.fit_percent), "chi2_reduced": self.chi2_reduced,
                "converged": self.converged, "nfev": self.nfev}


def _responses(obj, s: np.ndarray, n_expected: int) -> list[np.ndarray]:
    """Evaluate the model's output(s) at complex frequencies s."""
    items = list(obj) if isinstance(obj, (list, tuple)) else [obj]
    out: list[np.ndarray] = []
    for it in items:
        if callable(it) and not hasattr(it, "noutputs"):
            out.append(np.asarray(it(s), dtype=complex).reshape(-1, s.size))
            continue
        if hasattr(it, "noutputs"):  # python-control LTI (first input)
            if it.ninputs != 1 and it.noutputs * it.ninputs != 1:
                it = it[:, 0]
            resp = it.frequency_response(s.imag, squeeze=False)
            out.append(np.asarray(resp.complex, dtype=complex).reshape(it.noutputs, -1))
            continue
        out.append(np.asarray(it, dtype=complex).reshape(-1, s.size))
    rows = [r for a in out for r in a]
    if len(rows) != n_expected:
        raise InputError(f"the model returned {len(rows)} responses; expected {n_expected} "
                         f"(one per FRF output)")
    return rows


def fit_greybox(model: Callable[[np.ndarray], object], frfs: FRF | Sequence[FRF], x0,
                *, bounds=None, names: Sequence[str] | None = None,
                fmin_hz: float | None = None, fmax_hz: float | None = None,
                weighting: str = "variance", level: float = 0.90,
                max_nfev: int | None = None, **deprecated) -> GreyBoxFit:
    """Fit physical parameters of ``model`` jointly to the outputs of one or more FRFs.

    Parameters
    ----------
    model : callable
        ``model(theta) -> responses``: python-control systems (a sequence, one per output
        of all ``frfs`` in order, or one SIMO system), callables of ``s``, or arrays
        already evaluated at the FRF lines (``s = i w``, rad/s).
    frfs : FRF or sequence of FRF
    x0 : array
        Initial parameters (SI units).
    bounds : (lower, upper), optional
        Bounds per parameter; positive lower bounds make the search run in log scale.
    weighting : {'variance', 'none'}
        ``'variance'`` weights each line by the FRF's estimated standard deviation
        (the ML estimate for Gaussian errors on H); lines without one get the median.

    Returns
    -------
    GreyBoxFit
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "fit_greybox")
    frfs = [frfs] if isinstance(frfs, FRF) else list(frfs)
    if not frfs:
        raise InputError("give at least one FRF")
    x0 = np.asarray(x0, dtype=float)
    n_p = x0.size
    names = tuple(names) if names is not None else tuple(f"p{i}" for i in range(n_p))
    if len(names) != n_p:
        raise InputError(f"names has {len(names)} entries for {n_p} parameters")
    lo, hi = (np.full(n_p, -np.inf), np.full(n_p, np.inf)) if bounds is None else (
        np.broadcast_to(np.asarray(bounds[0], float), (n_p,)).copy(),
        np.broadcast_to(np.asarray(bounds[1], float), (n_p,)).copy())
    if np.any(lo >= hi) or np.any(x0 < lo) or np.any(x0 > hi):
        raise InputError("x0 must lie inside bounds, with lower < upper")
    band = fmin_hz is not None or fmax_hz is not None
    sel = [f.select(fmin_hz, fmax_hz) if band else f for f in frfs]
    s_list = [1j * f.w for f in sel]
    H_rows, sig_rows, s_rows = [], [], []
    for f, s in zip(sel, s_list):
        for k in range(f.n_outputs):
            H_rows.append(f.H[k])
            if weighting == "variance":
                sd = np.sqrt(f.variance[k])
                good = np.isfinite(sd) & (sd > 0)
                sd = np.where(good, sd, np.median(sd[good]) if good.any() else 1.0)
                sd = np.maximum(sd, 1e-3 * np.median(sd))
            elif weighting == "none":
                sd = np.full(f.f.size, np.median(np.abs(f.H[k])) or 1.0)
            else:
                raise InputError(f"weighting must be 'variance' or 'none' (got {weighting!r})")
            sig_rows.append(sd)
            s_rows.append(s)
    sp = SearchSpace(x0, lo, hi)  # positive parameters are searched in log scale
    to_theta = sp.theta

    def resid(q):
        th = to_theta(q)
        obj = model(th)
        rows: list[np.ndarray] = []
        seq = isinstance(obj, (list, tuple))
        if seq and len(obj) == len(H_rows):  # one system per output row
            for it, s in zip(obj, s_rows):
                rows += _responses(it, s, 1)
        elif seq and len(obj) == len(sel):  # one system per FRF
            for it, f, s in zip(obj, sel, s_list):
                rows += _responses(it, s, f.n_outputs)
        elif len(sel) == 1:
            rows += _responses(obj, s_list[0], sel[0].n_outputs)
        else:
            raise InputError(f"the model must return one system per FRF ({len(sel)}) or per "
                             f"output ({len(H_rows)})")
        # sd is the complex standard deviation: each of re/im has sd / sqrt(2)
        e = np.concatenate([(g - h) / sd * math.sqrt(2)
                            for g, h, sd in zip(rows, H_rows, sig_rows)])
        return np.concatenate([e.real, e.imag])

    sol = least_squares(resid, sp.q0, bounds=(sp.qlo, sp.qhi), x_scale="jac", method="trf",
                        jac="3-point", max_nfev=max_nfev or 100 * n_p, ftol=1e-12,
                        xtol=1e-12, gtol=1e-12)
    converged = bool(sol.status > 0)
    if not converged:
        warnings.warn(f"fit_greybox: did not converge in {sol.nfev} evaluations "
                      f"({sol.message})", RuntimeWarning, stacklevel=2)
    q = sol.x
    th = to_theta(q)
    r = sol.fun
    dof = max(1, r.size - n_p)
    chi2 = float(r @ r / dof)
    cond = conditioned_covariance(np.asarray(sol.jac))
    D = sp.dtheta(q)  # d theta / d q
    cov = cond.cov * chi2 * np.outer(D, D)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    std[cond.insensitive | cond.unbounded] = np.inf
    for msg in strong_correlations(corr, names, 0.999):
        warnings.warn(f"fit_greybox: {msg}", RuntimeWarning, stacklevel=2)
    e_all = resid(q)
    n = e_all.size // 2
    e = (e_all[:n] + 1j * e_all[n:])
    fits = []
    pos = 0
    for h, sd in zip(H_rows, sig_rows):
        ek = e[pos: pos + h.size] * sd / math.sqrt(2)
        pos += h.size
        fits.append(float(100 * (1 - np.linalg.norm(ek) / np.linalg.norm(h - h.mean()))))
    return GreyBoxFit(names, th, std, cov, level, tuple(fits), chi2,
                      converged and math.isfinite(chi2), int(sol.nfev))


# ------------------------------------------------- helpers shared with physical.py


class SearchSpace:
    """Search variables for bounded parameters: ``q = log(theta / x0)`` where the lower
    bound and the start are positive (intervals stay positive), ``q = (theta - x0) /
    scale`` otherwise (scale |x0|, half the bound span, or 1)."""

    def __init__(self, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        self.x0 = np.asarray(x0, float)
        self.logp = (lo > 0) & (self.x0 > 0)
        span = np.where(np.isfinite(hi - lo), (hi - lo) / 2, 1.0)
        self.lin = np.where(self.x0 != 0, np.abs(self.x0), np.where(span > 0, span, 1.0))
        self.q0, self.qlo, self.qhi = self.to_q(self.x0), self.to_q(lo), self.to_q(hi)

    def to_q(self, th) -> np.ndarray:
        th = np.asarray(th, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.logp, np.log(np.where(self.logp, th / self.x0, 1.0)),
                            (th - self.x0) / self.lin)

    def theta(self, q) -> np.ndarray:
        return np.where(self.logp, self.x0 * np.exp(np.where(self.logp, q, 0.0)),
                        self.x0 + np.asarray(q) * self.lin)

    def dtheta(self, q) -> np.ndarray:
        """d theta / d q per parameter."""
        return np.where(self.logp, self.theta(q), self.lin)


# Rank of the column-scaled Jacobian: a singular value below RANK_RTOL x the largest is
# taken as zero.  The Jacobians are central differences (step 1e-5 in the search
# variables), accurate to roughly sqrt(eps) of their largest entries, and the sandwich
# J' S J squares the singular values, so a direction below ~100 sqrt(eps) carries no
# information that survives double precision: whatever its computed variance, it is noise
# (the sign of a rounding-level eigenvalue, which BLAS threading and the optimiser's end
# point along the valley decide).
RANK_RTOL = 100 * math.sqrt(np.finfo(float).eps)  # ~1.5e-6
# a parameter whose weight in an unresolved direction exceeds this moves along it freely
LOADING_TOL = 1e-4


class Conditioning(NamedTuple):
    """What :func:`conditioned_covariance` found: the covariance in the search variables,
    parameters without influence, weak directions (for warnings) and parameters that lie
    in a direction the data do not resolve at all (reported as unbounded)."""

    cov: np.ndarray
    insensitive: np.ndarray
    null: np.ndarray
    unbounded: np.ndarray


def conditioned_covariance(J: np.ndarray, mid: np.ndarray | None = None) -> Conditioning:
    """``(J'J)^-1 mid (J'J)^-1`` (``mid = J'J``: ``(J'J)^-1``) through an SVD of the
    column-scaled Jacobian, positive semi-definite by construction; columns without
    influence are flagged (their rows NaN).  ``null`` holds the weak directions of the
    scaled Jacobian (singular value < 1e-4 of the largest; rows over all columns).

    Directions below :data:`RANK_RTOL` are not resolved by the data: the sandwich is
    formed on the resolved subspace only, and such a direction keeps the (huge) variance
    of the plain inverse, so that its parameters show a correlation of +-1, and is flagged
    in ``unbounded`` for every parameter with weight in it -- the same answer wherever
    along the valley the optimiser stopped.
    """
    n = J.shape[1]
    cn = np.linalg.norm(J, axis=0)
    insensitive = ~(cn > 1e-12 * max(float(cn.max(initial=0.0)), 1e-300))
    ok = ~insensitive
    cov = np.full((n, n), np.nan)
    null = np.zeros((0, n))
    unbounded = np.zeros(n, bool)
    if ok.any():
        Js = J[:, ok] / cn[ok]
        _, S, Vt = np.linalg.svd(Js, full_matrices=False)
        S = np.maximum(S, S[0] * 1e-14)
        L = (Vt.T / S) / cn[ok, None]  # (J'J)^-1 = L L'
        lost = S < RANK_RTOL * S[0]
        Vl = np.where(np.abs(Vt[lost]) > LOADING_TOL, Vt[lost], 0.0)
        unbounded[ok] = np.any(Vl != 0, axis=0)
        # a lost direction's variance goes to its own parameters only, not as rounding
        # into the resolved ones
        C_lost = (Vl.T / S[lost]) / cn[ok, None]
        Lr = L[:, ~lost]
        if mid is None:
            C = np.hstack([Lr, C_lost])
        else:  # L L' mid L L' = (L L' R)(L L' R)' with mid = R R', on the resolved part
            lam, U = np.linalg.eigh(mid[np.ix_(ok, ok)])
            C = np.hstack([(Lr @ Lr.T) @ (U * np.sqrt(np.clip(lam, 0, None))), C_lost])
        cov[np.ix_(ok, ok)] = C @ C.T
        weak = S < 1e-4 * S[0]
        null = np.zeros((int(weak.sum()), n))
        null[:, ok] = Vt[weak]
    return Conditioning(cov, insensitive, null, unbounded)


def strong_correlations(corr: np.ndarray, names, threshold: float) -> list[str]:
    """One message per parameter pair whose estimates correlate beyond ``threshold``."""
    out = []
    n = len(names)
    for i in range(n):
        for j in range(i + 1, n):
            r = corr[i, j]
            if np.isfinite(r) and abs(r) > threshold:
                out.append(f"{names[i]} and {names[j]} are strongly correlated (r = {r:+.4f}):"
                           f" the data fix a combination of them, not each; fix one of them")
    return out
