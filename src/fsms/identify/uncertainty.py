"""The uncertainty core of the FRF fits: weights, leakage kernels, covariance, intervals.

Shared by :func:`~fsms.identify.fit_tf` (rational fits), :func:`~fsms.identify.fit_greybox`
and :func:`~fsms.identify.physical.fit_physical` (physical parameters), so that the three
give their intervals one way:

* **weights** -- :func:`fit_weights`: each line's standard deviation from the FRF's error
  model (variance, coherence, none, or given);
* **kernels** -- :func:`window_kernel`: the Welch window's spectral kernel the model is
  smoothed by (the LPM's own per-line kernel is stored with the FRF);
* **covariance** -- least-squares residuals stacked ``[re; im]`` with Jacobian ``J``:
  the sandwich ``(J'J)^-1 J'RJ (J'J)^-1`` with the FRF's line correlation (:func:`sandwich`,
  :func:`lsq_covariance`), the exact error covariance of an LPM FRF
  (:func:`lpm_covariance`), or a delete-a-group jackknife over Welch segment groups
  (:func:`group_residuals`, :func:`jackknife_steps`, :func:`jackknife_covariance`), all
  through :func:`conditioned_covariance` (an SVD of the column-scaled Jacobian; directions
  the data do not resolve are flagged, not inverted into noise);
* **intervals** -- :func:`interval`: ONE convention (docs/decisions.md, ORD17-2): a
  quantity that is positive by nature (a natural frequency, a damping ratio, a parameter
  searched in log scale) gets an interval symmetric in its logarithm,
  ``x exp(+-z sd / x)`` (delta method: ``sd(log x) = sd / x``), so it stays positive and
  equals ``x +- z sd`` to first order when ``sd << x``; a signed quantity gets ``x +- z sd``.
  ``z`` is the normal quantile, or Student t with ``dof`` degrees of freedom for a
  jackknife (:func:`critical_value`).

Only numpy/scipy and :mod:`.frf` (the spectra-to-FRF estimator for delete-a-group
estimates); the fits import this module, never the reverse.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.special import ndtri, stdtrit  # the quantiles scipy.stats computes, lighter to import

from ..errors import InputError
from .frf import spectra_estimate
from .frf_error import LPMErrorModel, SegmentGroups, WelchErrorModel, error_model_from_info

__all__ = ["ANALYTIC_RTOL", "LOADING_TOL", "RANK_RTOL", "Block", "Conditioning", "SearchSpace",
           "conditioned_covariance", "critical_value", "fit_weights", "frf_group_residuals",
           "group_residuals", "interval", "jackknife_covariance", "jackknife_steps",
           "lpm_covariance", "lpm_lines", "lsq_covariance", "normal_covariance", "sandwich",
           "strong_correlations", "window_kernel"]

#: an interval's log half-width is capped here: a quantity the data do not bound gets
#: (~1e-304 x, ~1e304 x), finite, and :func:`interval` callers flag it as unbounded
_MAX_LOG_HALF_WIDTH = 700.0


# ---------------------------------------------------------------- intervals


def critical_value(level: float, dof: float = math.inf) -> float:
    """Two-sided quantile for a ``level`` interval: normal, or Student t with ``dof``."""
    q = 0.5 + level / 2
    return float(ndtri(q) if not math.isfinite(dof) else stdtrit(dof, q))


def interval(value, sd, z: float, log=True):
    """``(lo, hi)`` at critical value ``z``: symmetric in ``log(value)`` where ``log`` is
    true and ``value > 0`` (``value exp(+-z sd / value)``), else ``value +- z sd``.

    Works on scalars and arrays (``log`` broadcast).  An infinite ``sd`` gives ``(0, inf)``
    in log and ``(-inf, inf)`` otherwise.
    """
    v = np.asarray(value, float)
    s = np.asarray(sd, float)
    h = z * s
    use_log = np.asarray(log, bool) & (v > 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rel = np.minimum(np.where(use_log, h / np.where(v > 0, v, 1.0), 0.0),
                         _MAX_LOG_HALF_WIDTH)
        r = np.exp(rel)
        lo = np.where(use_log, np.where(np.isinf(h), 0.0, v / r), v - h)
        hi = np.where(use_log, np.where(np.isinf(h), np.inf, v * r), v + h)
    if lo.ndim == 0:
        return float(lo), float(hi)
    return lo, hi


# ---------------------------------------------------------------- weights and kernels


def fit_weights(frf, i, mode, keep, smooth: int):
    """``(sigma, raw variance)`` weighting output ``i`` of ``frf`` on the lines ``keep``:
    given (an array), or from the FRF's error model by ``mode`` (smoothed over ``smooth``
    lines)."""
    H = frf.H[i, keep]
    if isinstance(mode, np.ndarray) or isinstance(mode, (list, tuple)):
        sig = np.asarray(mode, dtype=float)
        if sig.shape != H.shape:
            raise InputError(f"sigma has the wrong shape; expected {H.shape} instead of "
                             f"{sig.shape}")
    elif mode in ("variance", "auto"):
        var = np.asarray(frf.variance[i, keep], dtype=float)
        if not np.any(np.isfinite(var) & (var > 0)):
            if mode == "variance":
                raise InputError("this FRF has no variance estimates; use weighting='none'")
            var = np.ones(H.shape)
        raw = np.where(np.isfinite(var) & (var > 0), var, np.nanmedian(var[var > 0]))
        if smooth > 1 and frf.method == "welch":
            # weights from a running median of the variance: weights that follow each line's
            # own random error estimate correlate with that error and bias the poles
            from scipy.ndimage import median_filter

            var = median_filter(raw, size=int(smooth) | 1, mode="nearest")
        else:
            var = raw
        sig = np.sqrt(var)
        good = np.isfinite(sig) & (sig > 0)
        return np.maximum(np.where(good, sig, np.median(sig[good])),
                          1e-3 * np.median(sig[good])), raw
    elif mode == "coherence":
        g2 = np.clip(frf.coherence[i, keep], 1e-6, 1 - 1e-9)
        sig = np.abs(H) * np.sqrt((1 - g2) / g2)
    elif mode in ("none", None):
        sig = np.ones(H.shape)
    else:
        raise InputError(f"weighting must be 'variance', 'coherence', 'none' or an array "
                         f"(got {mode!r})")
    good = np.isfinite(sig) & (sig > 0)
    fill = np.median(sig[good]) if good.any() else 1.0
    sig = np.where(good, sig, fill)
    return np.maximum(sig, 1e-3 * np.median(sig)), None


def window_kernel(win: np.ndarray, fs: float, half_bins: int = 4, per_bin: int = 4):
    """Offsets (Hz) and weights of the spectral window |W(nu)|**2 (normalized to sum 1).

    ``E[Gxy](f) = integral |W(f - nu)|**2 G(nu) Suu(nu) dnu`` for a stationary process, so
    for broadband input the Welch H1 estimates the model smoothed by this kernel.  W is
    sampled at 1/per_bin of a line by one zero-padded FFT of the window.
    """
    n = win.size
    Wf = np.fft.fft(win, n * per_bin)
    k = np.arange(-half_bins * per_bin, half_bins * per_bin + 1)
    c = np.abs(Wf[k % Wf.size]) ** 2
    return k / per_bin * fs / n, c / c.sum()


# ---------------------------------------------------------------- search variables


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


# ---------------------------------------------------------------- covariance


# Rank of the column-scaled Jacobian: a singular value below RANK_RTOL x the largest is
# taken as zero.  The Jacobians are central differences (step 1e-5 in the search
# variables), accurate to roughly sqrt(eps) of their largest entries, and the sandwich
# J' S J squares the singular values, so a direction below ~100 sqrt(eps) carries no
# information that survives double precision: whatever its computed variance, it is noise
# (the sign of a rounding-level eigenvalue, which BLAS threading and the optimiser's end
# point along the valley decide).
RANK_RTOL = 100 * math.sqrt(np.finfo(float).eps)  # ~1.5e-6
# an analytic Jacobian (fit_tf's) is exact to rounding: only directions at rounding level
# (that of a least-squares solve of the scaled Jacobian) are unresolved
ANALYTIC_RTOL = 1e-12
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


def conditioned_covariance(J: np.ndarray, mid: np.ndarray | None = None, *,
                           rtol: float = RANK_RTOL) -> Conditioning:
    """``(J'J)^-1 mid (J'J)^-1`` (``mid = J'J``: ``(J'J)^-1``) through an SVD of the
    column-scaled Jacobian, positive semi-definite by construction; columns without
    influence are flagged (their rows NaN).  ``null`` holds the weak directions of the
    scaled Jacobian (singular value < 1e-4 of the largest; rows over all columns).

    Directions below ``rtol`` (default :data:`RANK_RTOL`, for finite-difference
    Jacobians; :data:`ANALYTIC_RTOL` for analytic ones) are not resolved by the data: the
    sandwich is formed on the resolved subspace only, and such a direction keeps the (huge) variance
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
        lost = S < rtol * S[0]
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


def sandwich(Jr: np.ndarray, rho: tuple[float, ...], K: int,
             v: np.ndarray | None = None) -> np.ndarray:
    """J' R J for residuals stacked [re(K); im(K)] with band correlation rho per block.

    ``v`` (K,) are the residuals' variances relative to the weights (1 if None).
    """
    if v is not None:
        Jr = Jr * np.sqrt(np.concatenate([v, v]))[:, None]
    M = Jr.T @ Jr
    for blk in (slice(0, K), slice(K, 2 * K)):
        Jb = Jr[blk]
        for j, r in enumerate(rho, 1):
            if j >= K:
                break
            C = Jb[:-j].T @ Jb[j:]
            M += r * (C + C.T)
    return M


def normal_covariance(J: np.ndarray, mid: np.ndarray) -> np.ndarray:
    """``(J'J)^+ mid (J'J)^+`` with NumPy's pseudo-inverse of the unscaled normal matrix
    (default cutoff): the rational fits' covariance.  Their analytic Jacobians have
    near-null directions (the FIR extension's numerator against the poles) that this
    cutoff drops; :func:`conditioned_covariance` keeps them, and the intervals of the
    unitau study then widen by up to 50 % and over-cover (docs/decisions.md, ORD17-3)."""
    try:
        P = np.linalg.pinv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full((J.shape[1], J.shape[1]), np.nan)
    return P @ mid @ P


class Block(NamedTuple):
    """One FRF output's share of a stacked residual vector (``[re(K); im(K)]``, in order):
    its line correlation ``rho`` and the residual variances relative to the weights ``v``
    (``None``: 1)."""

    K: int
    rho: tuple[float, ...]
    v: np.ndarray | None = None


def lsq_covariance(J: np.ndarray, blocks, scale: float) -> Conditioning:
    """Sandwich covariance ``scale (J'J)^-1 sum_b J_b' R_b J_b (J'J)^-1`` of a weighted
    least-squares fit whose residuals are the ``blocks`` (:class:`Block`) stacked in order,
    through :func:`conditioned_covariance`; ``scale`` is 1 for stated variances or the
    reduced chi-square."""
    mid = np.zeros((J.shape[1], J.shape[1]))
    pos = 0
    for b in blocks:
        Jb = J[pos: pos + 2 * b.K]
        pos += 2 * b.K
        mid += sandwich(Jb, b.rho, b.K, b.v)
    cond = conditioned_covariance(J, mid)
    return cond._replace(cov=cond.cov * scale)


def lpm_lines(lp: LPMErrorModel, f: np.ndarray) -> np.ndarray:
    """Indices of the lines ``f`` (Hz) among an LPM FRF's own lines."""
    lf = lp.f
    idx = np.clip(np.searchsorted(lf, f - 0.5 * lp.df), 0, lf.size - 1)  # nearest
    if not np.allclose(lf[idx], f, rtol=1e-12, atol=1e-9 * lp.df):
        raise InputError("the FRF lines do not match its LPM weights")
    return idx


def lpm_covariance(lp: LPMErrorModel, f: np.ndarray, i: int, J: np.ndarray,
                   sig: np.ndarray) -> np.ndarray:
    """``J' Cov(e) J`` for an LPM FRF: its errors are ``G_k - G = w_k . V(window_k)``.

    ``J`` (n_par, K) is the model Jacobian at the fitted lines ``f``, ``sig`` the weights.
    With ``h_pj = sum_k conj(J_pk) w_k(j - start_k) / sig_k**2`` over the DFT noise lines
    ``j`` (independent, circular, variance ``s_j**2``), the stacked real residual
    projections have covariance ``Re(H diag(s**2) H^H) / 2``.
    """
    lp = error_model_from_info(lp)  # an old-style info["lpm"] dict too
    idx = lpm_lines(lp, f)
    w, start = lp.weights[idx], lp.start[idx]
    m = w.shape[1]
    j0 = int(start.min())
    nj = int(start.max()) + m - j0
    Jw = np.conj(J) / sig**2  # (n_par, K): residuals are (G - H) / sig, projected on J / sig
    Hm = np.zeros((J.shape[0], nj), complex)
    for r in range(m):
        cols = start - j0 + r
        np.add.at(Hm.T, cols, (Jw * w[:, r]).T)
    # noise variance at every DFT line of the windows (the LPM's, interpolated)
    s2 = np.interp(np.arange(j0, j0 + nj), lp.k, lp.noise_var[i])
    return 0.5 * ((Hm * s2) @ Hm.conj().T).real


# ---------------------------------------------------------------- jackknife


def group_residuals(groups: SegmentGroups, f: np.ndarray, row: int, G: np.ndarray,
                    sig: np.ndarray, factor: float = 1.0) -> np.ndarray:
    """Residuals ``factor (G - H_g) / sig`` (stacked ``[re; im]``, one row per group) of
    the model response ``G`` at the lines ``f`` against each delete-a-group FRF ``H_g``
    (the Welch estimate of all segment groups but ``g``)."""
    gf = groups.f
    idx = np.clip(np.searchsorted(gf, f), 0, gf.size - 1)
    if not np.allclose(gf[idx], f, rtol=1e-12, atol=1e-12 * max(1.0, float(gf[-1]))):
        raise InputError("jackknife: the FRF lines do not match its segment groups")
    gxx, gyy, gxy = groups.Gxx[:, idx], groups.Gyy[:, row, idx], groups.Gxy[:, row, idx]
    txx, tyy, txy = gxx.sum(0), gyy.sum(0), gxy.sum(0)
    est = groups.estimator
    R = []
    for g in range(gxx.shape[0]):
        Hg = spectra_estimate(txx - gxx[g], tyy - gyy[g], txy - gxy[g], est)[0]
        e = (G - Hg) / sig * factor
        R.append(np.concatenate([e.real, e.imag]))
    return np.array(R)


def frf_group_residuals(items, factor: float = 1.0) -> np.ndarray | None:
    """Delete-a-group residuals of several FRF outputs side by side (columns: each item's
    stacked lines, in order), or None unless every FRF keeps >= 4 Welch segment groups (the
    same number).  ``items``: ``(frf, row, f, G, sig)`` -- the FRF, its output row, the
    fitted lines (Hz), the model response and the weights there."""
    R = None
    for frf, row, f, G, sig in items:
        em = frf.error_model
        groups = em.groups if isinstance(em, WelchErrorModel) else None
        if groups is None or len(groups.counts) < 4:
            return None
        e = group_residuals(groups, f, row, G, sig, factor)
        if R is not None and R.shape[0] != e.shape[0]:
            return None
        R = e if R is None else np.hstack([R, e])
    return R


def jackknife_steps(J: np.ndarray, R: np.ndarray, *, rtol: float = RANK_RTOL) -> np.ndarray:
    """Linearized delete-a-group estimates: one Gauss-Newton step ``-J^+ r_g`` from the
    full fit per group (rows of ``R``), ``J^+`` the conditioned pseudo-inverse."""
    P = conditioned_covariance(J, rtol=rtol).cov
    return -(P @ J.T @ R.T).T


def jackknife_covariance(steps: np.ndarray) -> np.ndarray:
    """Delete-a-group jackknife covariance ``(G - 1) / G sum (d_g - mean d)(...)'``."""
    G = steps.shape[0]
    d = steps - steps.mean(axis=0)
    return (G - 1) / G * d.T @ d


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
