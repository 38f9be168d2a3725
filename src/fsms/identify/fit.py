"""Rational transfer functions fitted to a measured FRF, with parameter covariance.

:func:`fit_tf` fits ``G(s) = N(s) / D(s) exp(-s tau)`` (or ``B(z) / A(z)`` in discrete time)
of given numerator and denominator orders to one output of an :class:`~fsms.identify.FRF`:

1. **Levy** linear least squares on ``N - H D`` (frequency scaled to ``s / w_s`` for
   conditioning),
2. **Sanathanan-Koerner** iterations (re-weighting by ``1 / |D_prev|``) until the poles
   settle,
3. **weighted nonlinear least squares** on ``(G - H) / sigma`` with ``sigma**2`` the FRF's
   estimated variance -- the maximum-likelihood estimate for Gaussian errors on H.  The
   denominator is parametrized by its factors (``s**2 + 2 zeta w s + w**2`` per complex
   pair, ``s + p`` per real pole; in discrete time ``z**2 - 2 r cos(theta) z + r**2`` and
   ``z - c``), so stability is a box constraint and the covariance of ``(w, zeta)`` is read
   directly off the Jacobian.

The covariance is ``s**2 (J'J)^-1`` (``s**2`` from the residuals unless
``absolute_sigma``), with a sandwich correction for the correlation that Welch windows
leave between neighbouring lines (``FRF.line_correlation``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from .._deprecation import deprecated_alias, renamed_band
from ..errors import InputError
from .data import check_fs
from .frf import spectra_estimate
from .frf_error import LPMErrorModel, WelchErrorModel, error_model_from_info
from .modal import Mode

__all__ = ["PAPER_STRUCTURES", "TFFit", "fit_tf", "paper_structure", "simulate_tf",
           "simulation_fit"]

_METHODS = ("ml", "sk", "levy")

#: Orders of the paper's analytic transfer functions (sec. 3): eq. 13, strain/modal
#: coordinate over the servo reference, ``s K_v K_f a(s) / ([s a(s) + K_v K_b b(s)] c(s))``
#: (a, b, c quadratics): 5 poles, 3 zeros of which one at s = 0; eq. 14, joint velocity
#: ``eta K_v b(s) / (s a(s) + K_v K_b b(s))``: 3 poles, 2 zeros.  (The factor a(s) shared by
#: numerator and denominator of eq. 13 is a physical constraint for the grey-box fit.)
# the highest denominator order fit_tf takes (30 modes)
MAX_FIT_ORDER = 60

PAPER_STRUCTURES = {"eq13": {"n_poles": 5, "n_zeros": 3, "zeros_at_origin": 1},
                    "eq14": {"n_poles": 3, "n_zeros": 2, "zeros_at_origin": 0}}


def paper_structure(name: str) -> dict:
    """Keyword arguments of :func:`fit_tf` for paper eq. 13 or 14 (``'eq13'``/``'eq14'``)."""
    if name not in PAPER_STRUCTURES:
        raise InputError(f"structure must be one of {', '.join(PAPER_STRUCTURES)} "
                         f"(got {name!r})")
    return dict(PAPER_STRUCTURES[name])


@dataclass(frozen=True)
class TFFit:
    """A fitted rational transfer function and its uncertainty.

    Attributes
    ----------
    num, den : arrays
        Coefficients, highest power first, in ``s`` (rad/s) or ``z``; ``den[0] == 1``.
    dt : float or None
        Sampling period in s for a discrete-time model (``None``: continuous).
    delay : float
        Input delay in s (``G(s) exp(-s delay)``).
    poles, zeros : complex arrays
        In ``s`` (rad/s) or ``z``.
    modes : list of Mode
        Complex pole pairs (continuous-time equivalents), with CIs.
    real_poles : array
        Real poles, as ``s`` in rad/s (continuous-time equivalents).
    params, cov : arrays
        Nonlinear parameter vector and its covariance (internal scaling, see ``param_names``).
    fit_percent : float
        ``100 (1 - ||H - G|| / ||H - mean(H)||)`` over the fitted lines.
    residuals : complex array
        ``G(jw) - H`` per fitted line.
    w : array
        Fitted lines in rad/s.
    converged : bool
    """

    num: np.ndarray
    den: np.ndarray
    dt: float | None
    delay: float
    poles: np.ndarray
    zeros: np.ndarray
    modes: tuple[Mode, ...]
    real_poles: np.ndarray
    params: np.ndarray
    cov: np.ndarray
    param_names: tuple[str, ...]
    fit_percent: float
    residuals: np.ndarray
    w: np.ndarray
    chi2_reduced: float
    converged: bool
    method: str
    level: float = 0.90
    info: dict = field(default_factory=dict, compare=False)

    def response(self, w) -> np.ndarray:
        """Complex frequency response at ``w`` (rad/s), delay included."""
        w = np.asarray(w, dtype=float)
        if self.dt is None:
            s = 1j * w
            return np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-s * self.delay)
        z = np.exp(1j * w * self.dt)
        return np.polyval(self.num, z) / np.polyval(self.den, z) * np.exp(-1j * w * self.delay)

    def tf(self):
        """python-control ``TransferFunction`` (the rational part; ``delay`` is separate)."""
        import control

        return control.tf(self.num, self.den) if self.dt is None else \
            control.tf(self.num, self.den, self.dt)

    def to_control(self):
        """python-control ``TransferFunction`` of the fit (the rational part, as
        :meth:`tf`; ``delay`` is separate)."""
        return self.tf()

    def to_dict(self) -> dict:
        return {"modes": [m.to_dict() for m in self.modes],
                "real_poles": [float(p) for p in self.real_poles],
                "num": [float(c) for c in self.num], "den": [float(c) for c in self.den],
                "dt": self.dt, "delay": self.delay, "frf_fit_percent": self.fit_percent,
                "chi2_reduced": self.chi2_reduced, "converged": self.converged,
                "method": self.method, "covariance": self.info.get("covariance"),
                "notes": list(self.info.get("notes", ()))}


# ---------------------------------------------------------------- parametrization


class _Model:
    """G(x) = x^m B(x) / prod q_i(x) * E(x) in a scaled variable x (s / w_s, or z)."""

    def __init__(self, n_pairs: int, n_real: int, nb: int, m0: int, discrete: bool,
                 fit_delay: bool, fixed_delay: float, x: np.ndarray, w: np.ndarray,
                 kernel: np.ndarray | None = None, gather: np.ndarray | None = None):
        self.n_pairs, self.n_real, self.nb, self.m0 = n_pairs, n_real, nb, m0
        self.discrete, self.fit_delay, self.fixed_delay = discrete, fit_delay, fixed_delay
        # x, w: the lines, or 2-D (kernel offsets x lines) for a shared (Welch) kernel, or
        # the DFT lines the per-line (LPM) kernel reaches, with ``gather`` (offsets x lines)
        # indexing into them: overlapping windows evaluate each line once
        self.x, self.w = x, w
        self.kernel, self.gather = kernel, gather
        self.xpow = np.stack([x ** (j + m0) for j in range(nb)]) if nb else np.zeros(
            (0,) + x.shape)
        self.n_par = nb + 2 * n_pairs + n_real + int(fit_delay)

    def split(self, p):
        b = p[: self.nb]
        pr = p[self.nb: self.nb + 2 * self.n_pairs].reshape(self.n_pairs, 2)
        re = p[self.nb + 2 * self.n_pairs: self.nb + 2 * self.n_pairs + self.n_real]
        tau = p[-1] if self.fit_delay else self.fixed_delay
        return b, pr, re, tau

    def _factors(self, pr, re):
        x = self.x
        q, dq = [], []
        for a, c in pr:
            if self.discrete:  # (r, theta)
                q.append(x * x - 2 * a * math.cos(c) * x + a * a)
                dq.append((-2 * math.cos(c) * x + 2 * a, 2 * a * math.sin(c) * x))
            else:  # (w, zeta)
                q.append(x * x + 2 * c * a * x + a * a)
                dq.append((2 * c * x + 2 * a, 2 * a * x))
        for c in re:
            if self.discrete:
                q.append(x - c)
                dq.append((-np.ones_like(x),))
            else:
                q.append(x + c)
                dq.append((np.ones_like(x),))
        return q, dq

    def delay_factor(self, tau):
        if tau == 0:
            return 1.0
        if self.discrete:
            return np.exp(-1j * self.w * tau)
        return np.exp(-self.x * tau)

    def eval(self, p, jac: bool = False):
        b, pr, re, tau = self.split(p)
        N = np.tensordot(b, self.xpow, 1) if self.nb else np.zeros_like(self.x)
        q, dq = self._factors(pr, re)
        D = np.prod(q, axis=0) if q else np.ones_like(self.x)
        E = self.delay_factor(tau)
        G = N / D * E
        if not jac:
            return G if self.kernel is None else self._smooth(G)
        J = np.empty((self.n_par,) + self.x.shape, complex)
        J[: self.nb] = self.xpow / D * E
        k = self.nb
        for qi, dqi in zip(q, dq):
            for d in dqi:
                J[k] = -G / qi * d
                k += 1
        if self.fit_delay:
            J[k] = (-1j * self.w * G) if self.discrete else (-self.x * G)
        if self.kernel is not None:
            return self._smooth(G), self._smooth(J)
        return G, J

    def _smooth(self, G):
        """The estimator's kernel applied over the last axes: shared (Welch) or per line."""
        if self.gather is None:
            return np.tensordot(G, self.kernel, axes=([-2], [0]))
        out = 0
        for r in range(self.kernel.shape[0]):
            out = out + self.kernel[r] * G[..., self.gather[r]]
        return out

    def polys(self, p):
        """Numerator and denominator polynomials in x (highest first)."""
        b, pr, re, _ = self.split(p)
        num = np.concatenate([b[::-1], np.zeros(max(0, self.m0))]) if self.nb else np.zeros(1)
        den = np.concatenate([[1.0], np.zeros(max(0, -self.m0))])  # z**e: FIR extension
        for a, c in pr:
            den = np.polymul(den, [1, -2 * a * math.cos(c), a * a] if self.discrete
                             else [1, 2 * c * a, a * a])
        for c in re:
            den = np.polymul(den, [1, -c] if self.discrete else [1, c])
        return num, den


def _levy_sk(x, H, sig, nb, m0, n, iters, tol):
    """Levy start and Sanathanan-Koerner iterations; returns (b, a, n_iter, converged)."""
    K = x.size
    Xb = np.vstack([x ** (j + m0) for j in range(nb)]).T if nb else np.zeros((K, 0))
    Xa = np.vstack([x**i for i in range(n)]).T  # den = x^n + sum a_i x^i
    rhs0 = H * x**n
    wgt = 1 / sig
    a = None
    roots_prev = None
    converged = False
    n_done = 0
    for n_done in range(iters + 1):  # noqa: B007 - the count is returned
        if a is not None:
            wgt = 1 / (sig * np.abs(np.polyval(np.concatenate([[1.0], a[::-1]]), x)))
        A = np.hstack([Xb, -H[:, None] * Xa]) * wgt[:, None]
        rhs = rhs0 * wgt
        Ar = np.vstack([A.real, A.imag])
        br = np.concatenate([rhs.real, rhs.imag])
        scale = np.linalg.norm(Ar, axis=0)
        scale[scale == 0] = 1
        sol = np.linalg.lstsq(Ar / scale, br, rcond=None)[0] / scale
        b, a = sol[:nb], sol[nb:]
        roots = np.sort_complex(np.roots(np.concatenate([[1.0], a[::-1]])))
        if roots_prev is not None and roots.size == roots_prev.size:
            change = np.max(np.abs(roots - roots_prev) / np.maximum(np.abs(roots), 1e-12))
            if change < tol:
                converged = True
                break
        roots_prev = roots
    return b, a, n_done, converged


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


def _jackknife(groups, f, i, model, p, sig, bounds):
    """Delete-a-group jackknife covariance of the NLS parameters over Welch segment groups
    (:class:`~fsms.identify.frf_error.SegmentGroups`)."""
    gf = groups.f
    idx = np.searchsorted(gf, f)
    idx = np.clip(idx, 0, gf.size - 1)
    if not np.allclose(gf[idx], f, rtol=1e-12, atol=1e-12 * max(1.0, float(gf[-1]))):
        raise InputError("jackknife: the FRF lines do not match its segment groups")
    gxx, gyy, gxy = groups.Gxx[:, idx], groups.Gyy[:, i, idx], groups.Gxy[:, i, idx]
    txx, tyy, txy = gxx.sum(0), gyy.sum(0), gxy.sum(0)
    est = groups.estimator
    # linearized (one Gauss-Newton step) delete-a-group estimates around the full fit
    G0, J = model.eval(p, jac=True)
    J = (J / sig).T
    Jr = np.vstack([J.real, J.imag])
    scale = np.linalg.norm(Jr, axis=0)
    scale[scale == 0] = 1
    R = []
    for g in range(gxx.shape[0]):
        Hg = spectra_estimate(txx - gxx[g], tyy - gyy[g], txy - gxy[g], est)[0]
        e = (Hg - G0) / sig
        R.append(np.concatenate([e.real, e.imag]))
    steps = np.linalg.lstsq(Jr / scale, np.array(R).T, rcond=None)[0].T / scale
    thetas = p + steps
    th = np.array(thetas)
    G = th.shape[0]
    d = th - th.mean(axis=0)
    return (G - 1) / G * d.T @ d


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


def _lpm_lines(lp: LPMErrorModel, f: np.ndarray) -> np.ndarray:
    """Indices of the lines ``f`` (Hz) among an LPM FRF's own lines."""
    lf = lp.f
    idx = np.clip(np.searchsorted(lf, f - 0.5 * lp.df), 0, lf.size - 1)  # nearest
    if not np.allclose(lf[idx], f, rtol=1e-12, atol=1e-9 * lp.df):
        raise InputError("the FRF lines do not match its LPM weights")
    return idx


def _lpm_covariance(lp: LPMErrorModel, f: np.ndarray, i: int, J: np.ndarray,
                    sig: np.ndarray) -> np.ndarray:
    """``J' Cov(e) J`` for an LPM FRF: its errors are ``G_k - G = w_k . V(window_k)``.

    ``J`` (n_par, K) is the model Jacobian at the fitted lines ``f``, ``sig`` the weights.
    With ``h_pj = sum_k conj(J_pk) w_k(j - start_k) / sig_k**2`` over the DFT noise lines
    ``j`` (independent, circular, variance ``s_j**2``), the stacked real residual
    projections have covariance ``Re(H diag(s**2) H^H) / 2``.
    """
    lp = error_model_from_info(lp)  # an old-style info["lpm"] dict too
    idx = _lpm_lines(lp, f)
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


def _varpro(model, H, sig, p0, lo, hi, nb: int, max_nfev: int | None):
    """Weighted NLS by variable projection: the numerator coefficients enter linearly.

    For given poles (and delay) the numerator is the weighted linear least-squares
    solution; the search runs over the nonlinear parameters only, with Kaufman's
    Jacobian ``(I - Q Q') dr/dtheta``.  Same optimum as the joint search, far fewer
    iterations when the model has out-of-band poles the band hardly constrains.
    Returns ``least_squares``'s result with ``x`` the full parameter vector.
    """
    cache = {}

    def solve(theta):
        key = theta.tobytes()
        if key not in cache:
            cache.clear()
            p = np.concatenate([np.zeros(nb), theta])
            _, J = model.eval(p, jac=True)
            J = J / sig
            A = J[:nb].T
            Ar = np.vstack([A.real, A.imag])
            hr = np.concatenate([(H / sig).real, (H / sig).imag])
            Q, Rm = np.linalg.qr(Ar)
            b = np.linalg.lstsq(Rm, Q.T @ hr, rcond=None)[0]
            r = Ar @ b - hr
            # dG/dtheta at the full p: the pole columns of J scale with the numerator
            p[:nb] = b
            _, J2 = model.eval(p, jac=True)
            Jt = (J2[nb:] / sig).T
            Jt = np.vstack([Jt.real, Jt.imag])
            cache[key] = (b, r, Jt - Q @ (Q.T @ Jt))
        return cache[key]

    th0 = np.asarray(p0[nb:], float)
    sol = least_squares(lambda t: solve(t)[1], th0, jac=lambda t: solve(t)[2],
                        bounds=(lo[nb:], hi[nb:]), x_scale="jac", method="trf",
                        max_nfev=max_nfev or 200 * len(p0), ftol=1e-12, xtol=1e-12,
                        gtol=1e-12)
    b = solve(sol.x)[0]
    sol.x = np.concatenate([b, sol.x])
    return sol


def _out_of_band_pairs(k: int, w_max: float, discrete: bool, dt: float | None,
                       ws: float) -> np.ndarray:
    """``k`` complex pole pairs above the band (``w_max``), as roots in the fit variable.

    Spread geometrically from 1.5 ``w_max`` to 0.9 of the Nyquist frequency (discrete; 8
    ``w_max`` in continuous time), damping 0.1: a start for out-of-band dynamics.
    """
    top = 0.9 * math.pi / dt if discrete else 8 * w_max
    lo = min(1.5 * w_max, 0.8 * top)
    wn = lo * (top / lo) ** ((np.arange(k) + 0.5) / k)
    s = wn * (-0.1 + 1j * math.sqrt(1 - 0.01))
    r = np.exp(s * dt) if discrete else s / ws
    return np.concatenate([r, r.conj()])


def _ml_start(roots, b, x, Hc, sig, nb, m0, discrete, stable, delay, tau_int, frf,
              leakage, w, dt, ws):
    """Model, start vector, bounds and names of the factored NLS from denominator roots.

    ``b`` is the numerator to start from; ``None``: the weighted linear least-squares
    numerator for this denominator.
    """
    if stable:  # reflect unstable roots into the stable region
        if discrete:
            roots = np.where(np.abs(roots) > 1, 1 / np.conj(roots), roots)
        else:
            roots = np.where(roots.real > 0, -np.conj(roots), roots)
    pairs = sorted([r for r in roots if r.imag > 1e-12 * max(1.0, abs(r))], key=abs)
    reals = [r.real for r in roots if abs(r.imag) <= 1e-12 * max(1.0, abs(r))]
    if b is None:
        D = np.prod([x - r for r in roots], axis=0) if len(roots) else np.ones_like(x)
        A = np.stack([x ** (j + m0) / D / sig for j in range(nb)], axis=1)
        Ar, br = np.vstack([A.real, A.imag]), np.concatenate([(Hc / sig).real,
                                                              (Hc / sig).imag])
        sc = np.linalg.norm(Ar, axis=0)
        sc[sc == 0] = 1
        b = np.linalg.lstsq(Ar / sc, br, rcond=None)[0] / sc
    eps = 1e-9
    p0, lo, hi, names = list(b), [-np.inf] * nb, [np.inf] * nb, [f"b{j}" for j in range(nb)]
    for k, r in enumerate(pairs):
        if discrete:
            rr, th = float(abs(r)), float(np.angle(r))
            p0 += [min(rr, 1 - 1e-6) if stable else rr, th]
            lo += [0.0, eps]
            hi += [1 - eps if stable else np.inf, math.pi - eps]
            names += [f"r{k}", f"theta{k}"]
        else:
            wn, z = float(abs(r)), float(-r.real / abs(r))
            p0 += [wn, min(max(z, 1e-6), 1 - 1e-6) if stable else z]
            lo += [eps, eps if stable else -1.0]
            hi += [np.inf, 1.0]
            names += [f"w{k}", f"zeta{k}"]
    for k, r in enumerate(reals):
        if discrete:
            p0 += [float(np.clip(r, -1 + 1e-6, 1 - 1e-6)) if stable else float(r)]
            lo += [-1 + eps if stable else -np.inf]
            hi += [1 - eps if stable else np.inf]
        else:
            p0 += [max(-r, 1e-6) if stable else -r]
            lo += [0.0 if stable else -np.inf]
            hi += [np.inf]
        names.append(f"p{k}")
    if delay is True:
        p0.append(tau_int)
        lo.append(0.0)
        hi.append(np.inf)
        names.append("tau")
    # the model as the estimator sees it: smoothed by the Welch window's kernel, or by the
    # LPM's own per-line operator (E[G_k] = sum_r kernel[k, r] G(j_k + r): the LPM estimate
    # is linear in the data and flattens a resonance narrower than its window)
    em = frf.error_model
    win = em.window if isinstance(em, WelchErrorModel) else None
    lp = em if isinstance(em, LPMErrorModel) else None
    smooth = leakage is True or leakage == "auto"
    kernel = gather = None
    if smooth and lp is not None:
        idx = _lpm_lines(lp, w / (2 * np.pi))
        kernel = lp.kernel[idx].T
        jg = lp.start[idx][None, :] + np.arange(kernel.shape[0])[:, None]
        j0 = int(jg.min())
        wg, gather = 2 * np.pi * lp.df * np.arange(j0, int(jg.max()) + 1), jg - j0
    elif smooth and win is not None:
        off_hz, kernel = window_kernel(np.asarray(win), frf.fs)
        wg = w[None, :] + 2 * np.pi * off_hz[:, None]
    elif leakage is True:
        raise InputError("leakage=True needs a Welch FRF that records its window, or an LPM "
                         "FRF")
    if kernel is None:
        xg, wg = x, w
    else:
        xg = np.exp(1j * wg * dt) if discrete else 1j * wg / ws
    model = _Model(len(pairs), len(reals), nb, m0, discrete, delay is True,
                   tau_int if delay is not True else 0.0, xg, wg, kernel, gather)
    p0 = np.clip(np.array(p0, float), np.array(lo) + 1e-15, np.array(hi) - 1e-15)
    if delay is not True:
        model.fixed_delay = tau_int
    return model, p0, lo, hi, tuple(names), len(pairs), len(reals)


def fit_tf(frf, n_poles: int, n_zeros: int, *, output: int | str = 0,
           fmin_hz: float | None = None, fmax_hz: float | None = None, discrete: bool = False,
           dt: float | None = None, delay: bool | float = False, zeros_at_origin: int = 0,
           weighting="auto", stable: bool = True, method: str = "ml",
           sk_iterations: int = 30, sk_tol: float = 1e-9, max_nfev: int | None = None,
           absolute_sigma: bool = False, level: float = 0.90, leakage: bool | str = "auto",
           sigma_smooth: int = 31, covariance: str = "auto", init: str = "auto",
           **deprecated) -> TFFit:
    """Fit a rational transfer function of given orders to one output of an FRF.

    Parameters
    ----------
    frf : FRF
        The measured response (frequencies in Hz, as stored).
    n_poles, n_zeros : int
        Denominator and numerator orders (``n_zeros <= n_poles``); in discrete time the
        degrees of ``A(z)`` and ``B(z)``.
    output : int or str
        Which output of ``frf``.
    fmin_hz, fmax_hz : float, optional
        Frequency range to fit, Hz.
    discrete : bool
        Fit ``B(z)/A(z)`` with ``z = exp(i w dt)``; ``dt`` defaults to ``1 / frf.fs``.
    delay : bool or float
        ``True`` fits an input delay (s); a number fixes it.
    zeros_at_origin : int
        Force this many zeros at ``s = 0`` (e.g. 1 for paper eq. 13's factor ``s``);
        they count in ``n_zeros``.
    weighting : 'auto', 'variance', 'coherence', 'none' or array
        Standard deviations of the FRF lines: from ``frf.variance`` (ML), from coherence, none,
        or given.
    stable : bool
        Constrain the poles to the stable region.
    method : {'ml', 'sk', 'levy'}
        Stop after Levy, after SK, or refine by weighted nonlinear least squares (default).
    level : float
        Confidence level of the modes' intervals.
    leakage : 'auto' or bool
        Compare the model smoothed the way the estimator smooths the data with the FRF,
        instead of the bare model: for a Welch FRF by the window's spectral kernel
        ``|W|**2`` (the expected value of H1 for broadband input), for an LPM FRF by its
        own linear operator (``E[G_k] = sum_r w_k(r) U(k + r) G(k + r)``, the input's
        actual DFT included).  Removes the bias of resonances narrower than the window.
        'auto': when the FRF records its window or LPM weights.
    sigma_smooth : int
        Running-median length (lines) applied to Welch variances before weighting.
    covariance : {'auto', 'jackknife', 'sandwich', 'lpm'}
        'jackknife': delete-a-group jackknife over the Welch segment groups the FRF keeps
        (captures leakage errors and line correlation; Student-t intervals); 'sandwich':
        linearized ``(J'J)^-1 J'RJ (J'J)^-1`` with the per-line variances and the window's
        line correlation; 'lpm': the same with the exact error covariance of an LPM FRF
        (each line a known linear combination of the DFT noise, whose variance the LPM
        estimated).  'auto': 'lpm' for LPM FRFs, jackknife when the FRF has >= 4 segment
        groups, else 'sandwich'.  Scaled by ``max(1, chi2)`` unless ``absolute_sigma``.
    init : {'auto', 'sk'}
        Start of the NLS: 'sk' the Sanathanan-Koerner poles; 'auto' (with ``n_poles >=
        4``) also SK fits of lower orders with the missing pole pairs seeded above the band,
        keeping the lowest-cost NLS solution (high-order SK tends to place its extra poles
        on noise inside the band instead of on out-of-band dynamics).

    Returns
    -------
    TFFit

    Warns
    -----
    RuntimeWarning
        If the nonlinear least squares stop before converging (``max_nfev``), or SK does
        not settle with ``method='sk'``.
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "fit_tf")
    n_poles, n_zeros, zeros_at_origin = int(n_poles), int(n_zeros), int(zeros_at_origin)
    if n_poles < 1:
        raise InputError(f"n_poles must be >= 1 (got {n_poles})")
    if n_poles > MAX_FIT_ORDER or n_zeros > 2 * MAX_FIT_ORDER:
        # each extra order costs a dense solve per iteration and adds no physical mode
        # a measured FRF can support: 500 poles ran for hours
        raise InputError(f"n_poles must be at most {MAX_FIT_ORDER} and n_zeros at most "
                         f"{2 * MAX_FIT_ORDER} (got {n_poles}, {n_zeros}): fit a band "
                         "(fmin/fmax) with fewer modes")
    if n_zeros < 0 or (n_zeros > n_poles and not discrete):
        raise InputError(f"n_zeros must be between 0 and n_poles={n_poles} (got {n_zeros}); "
                         "only discrete fits may have more (a causal FIR extension)")
    if not 0 <= zeros_at_origin <= n_zeros:
        raise InputError(f"zeros_at_origin must be between 0 and n_zeros={n_zeros}")
    if method not in _METHODS:
        raise InputError(f"method must be one of {', '.join(_METHODS)} (got {method!r})")
    if not 0 < level < 1:
        raise InputError(f"level must be between 0 and 1 (got {level})")
    if init not in ("auto", "sk"):
        raise InputError(f"init must be 'auto' or 'sk' (got {init!r})")
    i = frf.output_index(output)
    keep = np.ones(frf.f.size, bool)
    if fmin_hz is not None:
        keep &= frf.f >= fmin_hz
    if fmax_hz is not None:
        keep &= frf.f <= fmax_hz
    keep &= frf.f > 0 if not discrete else frf.f >= 0
    keep &= np.isfinite(frf.H[i])
    nb = n_zeros - zeros_at_origin + 1
    # discrete n_zeros > n_poles: B(z) / (z**e A(z)), e fixed poles at the origin
    m0 = zeros_at_origin - max(0, n_zeros - n_poles)
    n_par = nb + n_poles + int(delay is True)
    if keep.sum() * 2 <= n_par:
        raise InputError(f"{int(keep.sum())} frequency lines in range: too few for "
                         f"{n_par} parameters")
    w = frf.w[keep]
    H = frf.H[i, keep]
    sig, var_raw = fit_weights(frf, i, weighting, keep, sigma_smooth)
    if discrete:
        if dt is None and not math.isfinite(frf.fs):
            raise InputError(f"a discrete fit needs the sampling rate, which this FRF "
                             f"({frf.method} file) does not store: give dt (--fs HZ)")
        dt = 1 / frf.fs if dt is None else float(dt)
        if not dt > 0:
            raise InputError(f"dt must be positive (got {dt})")
        if np.any(w * dt > math.pi * (1 + 1e-9)):
            raise InputError("discrete fit: lines above the Nyquist frequency of dt")
        ws = 1.0
        x = np.exp(1j * w * dt)
    else:
        dt = None
        ws = float(np.max(w))
        x = 1j * w / ws
    fixed_delay = 0.0 if isinstance(delay, bool) else float(delay)
    if not isinstance(delay, bool) and not (math.isfinite(fixed_delay) and fixed_delay >= 0):
        raise InputError(f"delay must be True/False or a non-negative number of s (got {delay})")
    # delay in internal units: continuous exp(-x tau ws), discrete exp(-i w tau)
    tau_int = fixed_delay * ws if not discrete else fixed_delay
    Hc = H * (np.exp(x * tau_int) if not discrete else np.exp(1j * w * tau_int))
    if delay is True:  # initial delay from the phase slope of H against an SK fit
        b0, a0, _, _ = _levy_sk(x, Hc, sig, nb, m0, n_poles, sk_iterations, sk_tol)
        G0 = (np.polyval(b0[::-1], x) * x**m0
              / np.polyval(np.concatenate([[1.0], a0[::-1]]), x))
        ph = np.unwrap(np.angle(H / G0))
        wt = 1 / sig**2 * np.abs(H) ** 2
        slope = -np.sum(wt * w * ph) / np.sum(wt * w * w)
        tau_s = max(0.0, float(slope))
        tau_int = tau_s * ws if not discrete else tau_s
        Hc = H * (np.exp(x * tau_int) if not discrete else np.exp(1j * w * tau_int))
    b, a, n_it, sk_conv = _levy_sk(x, Hc, sig, nb, m0, n_poles,
                                   0 if method == "levy" else sk_iterations, sk_tol)
    if method == "sk" and not sk_conv:
        warnings.warn(f"fit_tf: Sanathanan-Koerner iterations did not settle in "
                      f"{sk_iterations} iterations", RuntimeWarning, stacklevel=2)
    roots = np.roots(np.concatenate([[1.0], a[::-1]]))
    starts = [(roots, b)]
    if method == "ml" and init == "auto" and n_poles >= 4:
        # SK of a high order on noisy lines tends to spend its extra poles on noise
        # (near-cancelling pole-zero pairs inside the band).  Extra starts: SK of lower
        # orders plus the missing pole pairs seeded outside the band (out-of-band dynamics
        # seen as a smooth residual); the ML fit with the lowest cost wins.
        for extra in range(1, n_poles // 2):
            n_lo = n_poles - 2 * extra
            _, a_lo, _, _ = _levy_sk(x, Hc, sig, max(1, nb - 2 * extra), m0, n_lo,
                                     sk_iterations, sk_tol)
            seeds = _out_of_band_pairs(extra, float(np.max(w)), discrete, dt, ws)
            r_lo = np.concatenate([np.roots(np.concatenate([[1.0], a_lo[::-1]])), seeds])
            starts.append((r_lo, None))
    best = None
    for roots, b in starts:
        cand = _ml_start(roots, b, x, Hc, sig, nb, m0, discrete, stable,
                         delay, tau_int, frf, leakage, w, dt, ws)
        model, p0, lo, hi, names, n_pairs_c, n_real_c = cand

        def resid(p, model=model):
            e = (model.eval(p) - H) / sig
            return np.concatenate([e.real, e.imag])

        def jac(p, model=model):
            _, J = model.eval(p, jac=True)
            J = (J / sig).T
            return np.vstack([J.real, J.imag])

        if method == "ml":
            sol = _varpro(model, H, sig, p0, lo, hi, nb, max_nfev)
            cost, p_c = float(sol.cost), sol.x
        else:
            sol, p_c = None, p0
            cost = float(np.sum(resid(p0) ** 2) / 2)
        if best is None or cost < best[0]:
            best = (cost, p_c, sol, model, lo, hi, names, n_pairs_c, n_real_c, resid, jac)
    _, p, sol, model, lo, hi, names, n_pairs, n_real, resid, jac = best
    pairs, reals = range(n_pairs), range(n_real)
    converged = True
    if method == "ml":
        converged = bool(sol.status > 0)
        if not converged:
            warnings.warn(f"fit_tf: nonlinear least squares did not converge in {sol.nfev} "
                          f"function evaluations ({sol.message})", RuntimeWarning,
                          stacklevel=2)
    else:
        converged = bool(sk_conv) or method == "levy"
    r = resid(p)
    Jr = jac(p)
    dof = max(1, r.size - p.size)
    chi2 = float(r @ r / dof)
    try:
        JtJ_inv = np.linalg.pinv(Jr.T @ Jr)
        if var_raw is not None:
            # honest covariance: weights are smoothed, the errors have the per-line variance;
            # each of re/im of a line carries half of its complex variance
            v = var_raw / sig**2 / 2
            e = model.eval(p) - H
            chi2_raw = float(np.sum(np.abs(e) ** 2 / var_raw) / max(1, w.size - p.size / 2))
            Mid = sandwich(Jr, frf.line_correlation, w.size, v)
            cov = JtJ_inv @ Mid @ JtJ_inv * (1.0 if absolute_sigma else max(1.0, chi2_raw))
            chi2 = chi2_raw
        else:
            Mid = sandwich(Jr, frf.line_correlation, w.size)
            cov = JtJ_inv @ Mid @ JtJ_inv * (1.0 if absolute_sigma else chi2)
    except np.linalg.LinAlgError:
        cov = np.full((p.size, p.size), np.nan)
    em = frf.error_model
    groups = em.groups if isinstance(em, WelchErrorModel) else None
    lpm = em if isinstance(em, LPMErrorModel) else None
    if covariance not in ("auto", "jackknife", "sandwich", "lpm"):
        raise InputError(f"covariance must be 'auto', 'jackknife', 'sandwich' or 'lpm' "
                         f"(got {covariance!r})")
    if covariance == "lpm" and lpm is None:
        raise InputError("covariance='lpm' needs an LPM FRF (estimate_frf(..., "
                         "estimator='LPM'))")
    cov_kind = "sandwich"
    if lpm is not None and covariance in ("auto", "lpm"):
        cov_kind = "lpm"
        _, Jc = model.eval(p, jac=True)
        Mid = _lpm_covariance(lpm, frf.f[keep], i, Jc, sig)
        chi2 = float(r @ r / max(1, w.size - p.size / 2))  # r: the weighted residuals
        cov = JtJ_inv @ Mid @ JtJ_inv * (1.0 if absolute_sigma else max(1.0, chi2))
    if covariance == "jackknife" and (groups is None or len(groups.counts) < 4):
        raise InputError("covariance='jackknife' needs a Welch FRF with >= 4 segment groups")
    cov_dof = math.inf
    if method == "ml" and groups is not None and len(groups.counts) >= 4 and \
            covariance in ("auto", "jackknife"):
        cov = _jackknife(groups, frf.f[keep], i, model, p, sig, (lo, hi))
        cov_dof = len(groups.counts) - 1
        cov_kind = "jackknife"
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    # modes with CIs, physical units
    modes = []
    off = nb
    for k in range(len(pairs)):
        a_, c_ = p[off + 2 * k], p[off + 2 * k + 1]
        if discrete:
            s = complex(math.log(a_), c_) / dt
            wn, z = abs(s), -s.real / abs(s)
            # delta method: d(wn, z)/d(r, theta)
            dsdr, dsdth = 1 / (a_ * dt), 1j / dt
            gw = np.array([(s.conjugate() * dsdr).real, (s.conjugate() * dsdth).real]) / wn
            gz = np.array([-(dsdr.real) / wn + s.real / wn**2 * gw[0],
                           -(dsdth.real) / wn + s.real / wn**2 * gw[1]])
            C = cov[off + 2 * k: off + 2 * k + 2, off + 2 * k: off + 2 * k + 2]
            modes.append(Mode(wn, z, float(np.sqrt(max(gw @ C @ gw, 0))),
                              float(np.sqrt(max(gz @ C @ gz, 0))), level, cov_dof))
        else:
            modes.append(Mode(a_ * ws, c_, sd[off + 2 * k] * ws, sd[off + 2 * k + 1], level,
                              cov_dof))
    roff = off + 2 * len(pairs)
    real_poles = []
    for k in range(len(reals)):
        c_ = p[roff + k]
        real_poles.append(-c_ * ws if not discrete else
                          (math.log(c_) / dt if c_ > 0 else complex(np.log(complex(c_))) / dt))
    # polynomials in physical units
    num_x, den_x = model.polys(p)
    if discrete:
        num, den = num_x, den_x
    else:
        num = num_x / ws ** np.arange(num_x.size - 1, -1, -1)
        den = den_x / ws ** np.arange(den_x.size - 1, -1, -1)
        num, den = num / den[0], den / den[0]
    tau_s = (p[-1] if delay is True else tau_int) / (ws if not discrete else 1.0)
    G = model.eval(p)
    fitp = float(100 * (1 - np.linalg.norm(H - G) / np.linalg.norm(H - H.mean())))
    poles = np.roots(den)
    zeros = np.roots(num) if num.size > 1 else np.zeros(0, complex)
    modes = sorted(modes, key=lambda m: m.omega)
    return TFFit(np.asarray(num), np.asarray(den), dt, float(tau_s), poles, zeros,
                 tuple(modes), np.real_if_close(real_poles),
                 p, cov, tuple(names), fitp, G - H, w, chi2, converged, method, level,
                 {"sk_iterations": n_it, "sk_converged": sk_conv, "w_scale": ws,
                  "sigma": sig, "covariance": cov_kind,
                  "notes": error_model_notes(frf, weighting),
                  "warnings": resolution_warnings(modes, frf, model.gather is not None)})


def error_model_notes(frf, weighting="auto") -> tuple[str, ...]:
    """What a fit of ``frf`` lacks when the FRF carries no error model (an FRF read from a
    UFF/CSV file of another tool, or an fsms HDF5 file written before error models were
    stored): said in the result instead of guessed silently."""
    if frf.error_model is not None or not isinstance(weighting, str) or \
            weighting not in ("auto", "variance"):
        return ()
    has_var = bool(np.any(np.isfinite(frf.variance) & (frf.variance > 0)))
    how = ("lines weighted by its stored variances" if has_var else
           "equal weights on every line (no variances)")
    return (f"the FRF ({frf.method}) carries no error model: {how}, no leakage kernel, "
            "intervals from the linearized sandwich scaled by the residuals (no jackknife "
            "or LPM covariance)",)


#: half-power bandwidths (2 zeta f) narrower than this many DFT lines of an LPM FRF bias the
#: damping up when the model is fitted to the LPM estimates directly (``leakage=False``):
#: unitau's 2 Hz mode (zeta 0.018) +15 % at 2.3 lines, +2.4 % at 4.5, +0.4 % at 6.8, < 0.1 %
#: from 9; through the LPM's kernel (the default) +1.8 %, +0.5 %, -0.1 %
#: (benchmarks/bench_identify_resolution.py, docs/bench-identify.md)
LPM_MIN_LINES = 8.0
#: ... and through the kernel, where what is left is the transient's non-polynomial part on
#: records that are short against the decay (a 3 Hz IIR mode from rest, 20 s: +2.3 % at
#: 3.3 lines, +7 % at 1.6)
LPM_KERNEL_MIN_LINES = 4.0


def resolution_warnings(modes, frf, kernel: bool = True) -> tuple[str, ...]:
    """Modes too sharp for an LPM FRF's resolution, as one message each.

    The local polynomials span ``2n + 1`` lines: fitted directly, a resonance whose
    half-power bandwidth ``2 zeta f`` covers fewer than :data:`LPM_MIN_LINES` lines is
    flattened and its damping comes out too high; fitted through the LPM's kernel
    (``kernel=True``, what ``fit_tf`` does by default) the flattening is modelled and only
    records shorter than :data:`LPM_KERNEL_MIN_LINES` lines per bandwidth are flagged (the
    transient).  The interval may or may not reach the truth.  Welch FRFs are fitted through
    the window's leakage kernel and whole-period DFTs have no leakage: no warning there.
    """
    lp = frf.error_model
    if frf.method != "lpm" or not isinstance(lp, LPMErrorModel):
        return ()
    df = lp.df
    limit = LPM_KERNEL_MIN_LINES if kernel else LPM_MIN_LINES
    out = []
    for m in modes:
        bw = 2 * m.zeta * m.f_hz
        lines = bw / df
        if 0 < lines < limit:
            why = ("the LPM's transient term may bias its damping high (a 3 Hz IIR mode: "
                   "+2.3 % at 3.3 lines)" if kernel else
                   "fitted directly to the LPM, its damping is likely biased high (unitau's "
                   "2 Hz mode: +15 % at 2.3 lines, +2.4 % at 4.5; fit with leakage='auto')")
            out.append(f"the {m.f_hz:.4g} Hz mode (zeta {m.zeta:.3g}) spans {lines:.1f} "
                       f"lines of the {1 / df:.4g} s record's LPM FRF (half-power bandwidth "
                       f"{bw:.3g} Hz, lines {df:.3g} Hz apart): {why}; record >= "
                       f"{limit / bw:.3g} s")
    return tuple(out)


# ---------------------------------------------------------------- time-domain check


def simulate_tf(fit: TFFit, u, fs: float, *, periodic: bool = False) -> np.ndarray:
    """Output of the fitted transfer-function model for input ``u`` sampled at ``fs`` Hz.

    ``periodic=True`` gives the periodic steady state (each DFT line of ``u`` times the
    model's response at that line); otherwise the response from rest: ``lsim`` with
    linear interpolation of ``u`` for a continuous model, ``lfilter`` for a discrete one.
    """
    from scipy import signal as sg

    fs = check_fs(fs)
    u = np.asarray(u, dtype=float)
    n = u.size
    if periodic:
        U = np.fft.rfft(u)
        wk = 2 * np.pi * np.fft.rfftfreq(n, 1 / fs)
        G = fit.response(wk)
        if n % 2 == 0:
            G[-1] = G[-1].real
        G[0] = G[0].real
        return np.fft.irfft(G * U, n)
    t = np.arange(n) / fs
    if fit.dt is None:
        ud = np.interp(t - fit.delay, t, u, left=0.0) if fit.delay else u
        num = np.trim_zeros(fit.num, "f") if np.any(fit.num) else np.zeros(1)
        return sg.lsim((num, fit.den), ud, t)[1]
    shift = fit.delay
    ud = np.interp(t - shift, t, u, left=0.0) if shift else u
    nd = fit.den.size - 1
    b = np.concatenate([np.zeros(nd - (fit.num.size - 1)), fit.num])
    return sg.lfilter(b, fit.den, ud)


def simulation_fit(fit: TFFit, u, y, fs: float, *, periodic: bool = False) -> tuple[float,
                                                                                     np.ndarray]:
    """``(fit_percent, y_model)``: ``100 (1 - ||y - y_model|| / ||y - mean(y)||)``."""
    y = np.asarray(y, dtype=float)
    ym = simulate_tf(fit, u, fs, periodic=periodic)
    return float(100 * (1 - np.linalg.norm(y - ym) / np.linalg.norm(y - y.mean()))), ym


#: deprecated name of :func:`simulate_tf` (it clashed with :func:`fsms.simulate`)
simulate = deprecated_alias(simulate_tf, "simulate")
