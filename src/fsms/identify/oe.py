"""Output-error identification in the time domain: ``y(t) = G(q) u(t) + v(t)``.

:func:`fit_oe` fits a rational transfer function of given orders to a sampled input/output
record by minimizing the *simulation* error ``y - G u`` (the prediction error of the
output-error model) with :func:`scipy.optimize.least_squares`:

* **discrete time** ``B(z) / A(z)`` (the convention of :func:`~fsms.identify.fit_tf`), or
  **continuous time** ``N(s) / D(s)`` with the input held between samples (zero-order
  hold, as a DAQ does): the sampled model is the exact ZOH discretization;
* the denominator is parametrized by its factors as in ``fit_tf`` (``(r, theta)`` or
  ``(w, zeta)`` per complex pair, one number per real pole), so stability is a box
  constraint and the modes' covariance comes straight off the Jacobian;
* for given poles the simulated output is *linear* in the numerator and in the initial
  state (the free response of ``1 / A``), so both are solved by linear least squares
  (variable projection) and the search runs over the poles only;
* several starts (the frequency-domain fit when one is given, an ARX equation-error fit,
  Steiglitz-McBride iterations from it, a PO-MOESP subspace model); the lowest
  simulation cost wins.

The covariance is the sandwich ``(J'J)^-1 J' R J (J'J)^-1`` with ``R`` the residuals'
autocovariance (Bartlett-tapered): the OE residual is the output noise, usually coloured,
and treating it as white would make the intervals too narrow.  Modes and their intervals
follow the conventions of :class:`~fsms.identify.Mode` (normal-theory, the damping's
interval symmetric in ``log zeta``).  The result is a :class:`~fsms.identify.TFFit` with
``method == 'oe'``; ``info`` holds the initial state, the starts tried and the residuals.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import signal as sg
from scipy.optimize import least_squares

from ..errors import InputError
from .data import check_fs
from .fit import MAX_FIT_ORDER, TFFit
from .modal import Mode

__all__ = ["fit_oe", "free_response_basis", "sampled_filter", "simulate_from_state"]


# ---------------------------------------------------------------- sampled models


def sampled_filter(fit: TFFit, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` of the sampled model of ``fit`` for ``scipy.signal.lfilter`` (same length).

    A discrete fit as it stands; a continuous one discretized at ``fs`` with the hold it
    was identified under: ``fit.info['hold']`` ('zoh' for :func:`fit_oe`, the input held
    between samples), else 'foh' (linear interpolation of the input, what
    :func:`~fsms.identify.simulate_tf` assumes for a frequency-domain fit).  An input delay
    must be a whole number of samples here (it becomes leading zeros of ``b``).
    """
    fs = check_fs(fs)
    dt = 1 / fs
    if fit.dt is None:
        num = np.trim_zeros(np.asarray(fit.num, float), "f")
        if num.size == 0:
            num = np.zeros(1)
        hold = fit.info.get("hold", "foh") if isinstance(fit.info, dict) else "foh"
        bd, ad, _ = sg.cont2discrete((num, np.asarray(fit.den, float)), dt, method=hold)
        b, a = np.ravel(bd), np.ravel(ad)
        k = fit.delay * fs
    else:
        if not math.isclose(fit.dt, dt, rel_tol=1e-9):
            raise InputError(f"the discrete model has dt {fit.dt:g} s but the record's fs "
                             f"is {fs:g} Hz")
        a = np.asarray(fit.den, float)
        b = np.concatenate([np.zeros(a.size - np.asarray(fit.num).size), fit.num])
        k = fit.delay / dt
    if fit.delay:
        if abs(k - round(k)) > 1e-6:
            raise InputError(f"an input delay of {fit.delay:g} s is not a whole number of "
                             "samples: simulate with simulate_tf")
        b = np.concatenate([np.zeros(int(round(k))), b])
        a = np.concatenate([a, np.zeros(int(round(k)))])
    n = max(a.size, b.size)
    return np.pad(b, (0, n - b.size)), np.pad(a, (0, n - a.size))


def free_response_basis(a: np.ndarray, n_samples: int) -> np.ndarray:
    """``(n_samples, len(a) - 1)`` free responses of ``1 / A(q)``: one per initial state.

    Any initial condition of a filter with denominator ``a`` gives an output in their span,
    so the initial state enters the simulated output linearly.
    """
    n = a.size - 1
    z = np.zeros(n_samples)
    cols = []
    for k in range(n):
        zi = np.zeros(n)
        zi[k] = 1.0
        cols.append(sg.lfilter([1.0], a, z, zi=zi)[0])
    return np.column_stack(cols) if cols else np.zeros((n_samples, 0))


def simulate_from_state(fit: TFFit, u, y, fs: float, *,
                        initial_state: str = "estimate") -> tuple[np.ndarray, np.ndarray]:
    """``(y_model, x0)``: the model's output for input ``u``, from an initial state.

    ``initial_state='estimate'``: the initial state that best explains ``y`` (linear least
    squares over the free responses; what a validation on a record that does not start at
    rest needs), ``'zero'``: from rest.  ``x0`` are the free-response coefficients.
    """
    u, y = np.asarray(u, float), np.asarray(y, float)
    b, a = sampled_filter(fit, fs)
    ym = sg.lfilter(b, a, u)
    if initial_state == "zero":
        return ym, np.zeros(0)
    if initial_state != "estimate":
        raise InputError(f"initial_state must be 'estimate' or 'zero' (got {initial_state!r})")
    F = free_response_basis(a, u.size)
    x0 = np.linalg.lstsq(F, y - ym, rcond=None)[0] if F.shape[1] else np.zeros(0)
    return ym + F @ x0, x0


# ---------------------------------------------------------------- the OE model


class _OEModel:
    """Simulated output ``Phi(theta) c`` of ``B / A`` with ``c = [b; x0]``.

    ``theta``: per complex pair ``(r, angle)`` (discrete) or ``(w / ws, zeta)``
    (continuous), then one number per real pole (``z``-root, or ``-s / ws``).
    """

    def __init__(self, n_pairs: int, n_real: int, n_zeros: int, discrete: bool,
                 dt: float, ws: float):
        self.n_pairs, self.n_real, self.m = n_pairs, n_real, n_zeros
        self.n = 2 * n_pairs + n_real
        self.discrete, self.dt, self.ws = discrete, dt, ws
        self.nb = n_zeros + 1

    def den_x(self, theta) -> np.ndarray:
        """Denominator in the fit variable (``z``, or ``s / ws``), highest power first."""
        den = np.ones(1)
        for k in range(self.n_pairs):
            a, c = theta[2 * k], theta[2 * k + 1]
            den = np.polymul(den, [1, -2 * a * math.cos(c), a * a] if self.discrete
                             else [1, 2 * c * a, a * a])
        for c in theta[2 * self.n_pairs:]:
            den = np.polymul(den, [1, -c] if self.discrete else [1, c])
        return den

    def filters(self, theta):
        """Sampled ``(b_j, a)`` of each numerator basis function ``x**j / den(x)``."""
        den = self.den_x(theta)
        if self.discrete:
            order = max(self.n, self.m)  # n_zeros > n_poles: poles at z = 0 (FIR extension)
            a = np.concatenate([den, np.zeros(order - self.n)])
            bs = [np.eye(order + 1)[order - j] for j in range(self.nb)]
            return bs, a
        # ZOH of every x**j / den(x) by partial fractions (time scaled by ws: the step is
        # T = ws dt): 1 / den = sum_k r_k / (x - l_k), r_k = 1 / den'(l_k), and the ZOH of
        # 1 / (x - l) is ((e^{lT} - 1) / l) / (z - e^{lT}); distinct poles (repeated ones
        # have measure zero in the search)
        T = self.ws * self.dt
        lam = np.roots(den)
        r = 1 / np.polyval(np.polyder(den), lam)
        g = np.where(np.abs(lam) * T < 1e-12, T, np.expm1(lam * T) / np.where(
            lam == 0, 1, lam))
        zp = np.exp(lam * T)
        a = np.real(np.poly(zp))
        # sum_k c_k / (z - p_k) over the common denominator: c_k prod_{i != k} (z - p_i)
        others = [np.poly(np.delete(zp, k)) for k in range(self.n)]
        bs = []
        for j in range(self.nb):
            c = lam**j * r * g
            num = np.zeros(self.n + 1, complex)
            num[1:] = sum(ck * ok for ck, ok in zip(c, others))
            if j == self.n:  # x**n / den = 1 + sum_k l_k**n r_k / (x - l_k)
                num += np.poly(zp)
            bs.append(np.real(num))
        return bs, a

    def basis(self, theta, u, initial_state: bool):
        bs, a = self.filters(theta)
        cols = [sg.lfilter(b, a, u) for b in bs]
        Phi = np.column_stack(cols)
        if initial_state:
            Phi = np.hstack([Phi, free_response_basis(a, u.size)])
        return Phi

    def physical(self, theta, b):
        """``(num, den)`` in physical units: ``z`` (discrete) or ``s`` in rad/s."""
        den = self.den_x(theta)
        num = np.asarray(b[::-1], float)  # b_j multiplies x**j
        if self.discrete:
            if self.m > self.n:
                den = np.concatenate([den, np.zeros(self.m - self.n)])
            return num, den
        num = num / self.ws ** np.arange(num.size - 1, -1, -1)
        den = den / self.ws ** np.arange(den.size - 1, -1, -1)
        return num / den[0], den / den[0]


def _arx(u, y, n: int, n_zeros: int, delay: int):
    """Equation-error (ARX) fit ``A(q) y = q^-delay B(q) u``; returns ``A`` (monic, z)."""
    k0 = max(n, n_zeros + delay)
    N = u.size
    if N - k0 <= n + n_zeros + 1:
        raise InputError(f"{N} samples: too few for {n} poles and {n_zeros} zeros")
    cols = [-y[k0 - i: N - i] for i in range(1, n + 1)]
    cols += [u[k0 - delay - j: N - delay - j] for j in range(n_zeros + 1)]
    P = np.column_stack(cols)
    sc = np.linalg.norm(P, axis=0)
    sc[sc == 0] = 1
    sol = np.linalg.lstsq(P / sc, y[k0:], rcond=None)[0] / sc
    return np.concatenate([[1.0], sol[:n]])


def _steiglitz_mcbride(u, y, a, n: int, n_zeros: int, delay: int, iters: int = 15):
    """Steiglitz-McBride: ARX fits of the data prefiltered by ``1 / A_prev`` (an iterated
    instrumental-variable-like approach to the OE optimum)."""
    for _ in range(iters):
        if not np.all(np.abs(np.roots(a)) < 1):
            a = np.poly(_reflect(np.roots(a), True)).real
        try:
            a = _arx(sg.lfilter([1.0], a, u), sg.lfilter([1.0], a, y), n, n_zeros, delay)
        except np.linalg.LinAlgError:
            break
    return a


def _subspace_poles(u, y, n: int, block: int | None = None) -> np.ndarray:
    """Poles (``z``) of an order-``n`` PO-MOESP subspace model (past inputs and outputs as
    instruments: consistent for white or coloured output noise, no iterations)."""
    i = block or max(2 * n, 10)
    cols = u.size - 2 * i + 1
    if cols <= 4 * i:
        raise np.linalg.LinAlgError("too few samples for the subspace start")

    def hankel(x, start):
        return np.lib.stride_tricks.sliding_window_view(x[start:], cols)[:i]

    M = np.vstack([hankel(u, i), hankel(u, 0), hankel(y, 0), hankel(y, i)])
    L = np.linalg.qr(M.T, mode="r").T
    L32 = L[3 * i: 4 * i, i: 3 * i]
    U, S, _ = np.linalg.svd(L32)
    G = U[:, :n] * np.sqrt(S[:n])  # extended observability matrix
    A = np.linalg.lstsq(G[:-1], G[1:], rcond=None)[0]
    return np.linalg.eigvals(A)


def _reflect(roots, discrete: bool):
    """Unstable roots mirrored into the stable region."""
    roots = np.asarray(roots, complex)
    if discrete:
        return np.where(np.abs(roots) > 1, 1 / np.conj(roots), roots)
    return np.where(roots.real > 0, -np.conj(roots), roots)


def _theta_from_roots(roots, discrete: bool, ws: float):
    """Start vector, bounds and names of the pole parameters from roots (``z`` or ``s``)."""
    roots = _reflect(roots, discrete)
    tiny = 1e-12
    pairs = sorted([r for r in roots if r.imag > tiny * max(1.0, abs(r))], key=abs)
    reals = [r.real for r in roots if abs(r.imag) <= tiny * max(1.0, abs(r))]
    eps = 1e-9
    th, lo, hi, names = [], [], [], []
    for k, r in enumerate(pairs):
        if discrete:
            th += [min(abs(r), 1 - 1e-6), float(np.angle(r))]
            lo += [0.0, eps]
            hi += [1 - eps, math.pi - eps]
            names += [f"r{k}", f"theta{k}"]
        else:
            th += [abs(r) / ws, min(max(-r.real / abs(r), 1e-6), 1 - 1e-6)]
            lo += [eps, eps]
            hi += [np.inf, 1.0]
            names += [f"w{k}", f"zeta{k}"]
    for k, r in enumerate(reals):
        th.append(float(np.clip(r, -1 + 1e-6, 1 - 1e-6)) if discrete else max(-r / ws, 1e-6))
        lo.append(-1 + eps if discrete else 0.0)
        hi.append(1 - eps if discrete else np.inf)
        names.append(f"p{k}")
    lo, hi = np.array(lo), np.array(hi)
    th = np.clip(np.array(th, float), lo + 1e-12, hi - 1e-12)
    return th, lo, hi, names, len(pairs), len(reals)


def _hac_sandwich(J: np.ndarray, r: np.ndarray, max_lag: int) -> np.ndarray:
    """``(J'J)^-1 J' R J (J'J)^-1`` with ``R`` Toeplitz of the residuals' autocovariance,
    Bartlett-tapered to ``max_lag`` (positive semi-definite)."""
    N = r.size
    JtJ_inv = np.linalg.pinv(J.T @ J)
    gam = np.array([r[: N - k] @ r[k:] / N for k in range(max_lag + 1)])
    M = gam[0] * (J.T @ J)
    for k in range(1, max_lag + 1):
        C = J[:-k].T @ J[k:]
        M += (1 - k / (max_lag + 1)) * gam[k] * (C + C.T)
    return JtJ_inv @ M @ JtJ_inv


def _modes(model: _OEModel, theta, C, level: float):
    """Modes with standard deviations from the pole parameters and their covariance."""
    modes = []
    for k in range(model.n_pairs):
        a_, c_ = theta[2 * k], theta[2 * k + 1]
        Ck = C[2 * k: 2 * k + 2, 2 * k: 2 * k + 2]
        if model.discrete:
            dt = model.dt
            s = complex(math.log(a_), c_) / dt
            wn, z = abs(s), -s.real / abs(s)
            # gradients of wn = |s| and zeta = -Re s / |s| in (r, angle)
            ds = np.array([1 / (a_ * dt), 1j / dt])
            g_w = (np.conj(s) * ds).real / wn
            g_z = -ds.real / wn + s.real / wn**2 * g_w
            modes.append(Mode(float(wn), float(z), float(np.sqrt(max(g_w @ Ck @ g_w, 0))),
                              float(np.sqrt(max(g_z @ Ck @ g_z, 0))), level))
        else:
            ws = model.ws
            modes.append(Mode(float(a_ * ws), float(c_), float(np.sqrt(max(Ck[0, 0], 0))) * ws,
                              float(np.sqrt(max(Ck[1, 1], 0))), level))
    return sorted(modes, key=lambda m: m.omega)


def fit_oe(u, y, fs: float, n_poles: int, n_zeros: int, *, discrete: bool = False,
           initial_state: str = "estimate", start: TFFit | None = None, level: float = 0.90,
           input_delay: int = 0, max_nfev: int | None = None,
           cov_lags: int | None = None) -> TFFit:
    """Output-error fit of ``n_poles`` / ``n_zeros`` to a sampled record.

    Parameters
    ----------
    u, y : array_like
        Input and output samples (same length), equally spaced at ``fs`` Hz.
    fs : float
        Sampling rate, Hz.
    n_poles, n_zeros : int
        Denominator and numerator orders (as :func:`~fsms.identify.fit_tf`; only discrete
        fits may have ``n_zeros > n_poles``, the extra poles fixed at ``z = 0``).
    discrete : bool
        Fit ``B(z) / A(z)`` (``dt = 1 / fs``); else ``N(s) / D(s)`` sampled with a
        zero-order hold.
    initial_state : {'estimate', 'zero'}
        Estimate the initial state (the record need not start at rest) or start from rest.
    start : TFFit, optional
        A fit to start from as well (e.g. the frequency-domain :func:`fit_tf` of the same
        record); its poles join the ARX and Steiglitz-McBride starts.
    level : float
        Confidence level of the modes' intervals.
    input_delay : int
        Samples of pure delay in the ARX start's regression (the OE model has none).
    cov_lags : int, optional
        Lags of the residual autocovariance in the sandwich (default ``4 N**(1/3)``,
        at most ``N / 8``).

    Returns
    -------
    TFFit
        ``method == 'oe'``; ``fit_percent`` is the in-sample simulation fit (NRMSE %, the
        initial state estimated), ``residuals`` the simulation error, ``w`` empty;
        ``info['x0']`` the initial state's free-response coefficients, ``info['starts']``
        the simulation cost from each start.
    """
    fs = check_fs(fs)
    u, y = np.ravel(np.asarray(u, float)), np.ravel(np.asarray(y, float))
    if u.size != y.size:
        raise InputError(f"u and y must have the same length (got {u.size} and {y.size})")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise InputError("u and y must be finite (NaN or inf in the record)")
    n_poles, n_zeros = int(n_poles), int(n_zeros)
    if not 1 <= n_poles <= MAX_FIT_ORDER:
        raise InputError(f"n_poles must be between 1 and {MAX_FIT_ORDER} (got {n_poles})")
    if n_zeros < 0 or (n_zeros > n_poles and not discrete) or n_zeros > 2 * MAX_FIT_ORDER:
        raise InputError(f"n_zeros must be between 0 and n_poles={n_poles} (got {n_zeros}); "
                         "only discrete fits may have more (a causal FIR extension)")
    if initial_state not in ("estimate", "zero"):
        raise InputError(f"initial_state must be 'estimate' or 'zero' (got {initial_state!r})")
    if not 0 < level < 1:
        raise InputError(f"level must be between 0 and 1 (got {level})")
    n_par = n_zeros + 1 + n_poles + (max(n_poles, n_zeros) if initial_state == "estimate"
                                     else 0)
    if u.size < 2 * n_par + 4:
        raise InputError(f"{u.size} samples: too few for {n_par} parameters")
    if not np.any(u != u[0]):
        raise InputError("the input is constant: nothing to identify")
    if not np.any(y != y[0]):
        raise InputError("the output is constant: no response to the input to identify")
    dt = 1 / fs
    est_x0 = initial_state == "estimate"

    # starts: discrete-time roots of A(z)
    z_starts = {}
    try:
        a_arx = _arx(u, y, n_poles, min(n_zeros, n_poles), input_delay)
        z_starts["arx"] = np.roots(a_arx)
        z_starts["steiglitz-mcbride"] = np.roots(_steiglitz_mcbride(
            u, y, a_arx, n_poles, min(n_zeros, n_poles), input_delay))
    except np.linalg.LinAlgError:
        pass
    try:
        z_starts["subspace"] = _subspace_poles(u, y, n_poles)
    except np.linalg.LinAlgError:
        pass
    if start is not None:
        p = np.asarray(start.poles, complex)
        p = p[np.abs(p) > 1e-300] if start.dt is not None else p  # FIR-extension poles
        if p.size == n_poles:
            z_starts["frequency"] = p if start.dt is not None else np.exp(p * dt)
    if not z_starts:
        raise InputError("no start for the output-error fit (the regression is singular)")

    # continuous: scale s by the fastest start pole (conditioning of the polynomials)
    ws = 1.0
    if not discrete:
        s_all = np.concatenate([np.log(_reflect(r, True).astype(complex) + 0j) / dt
                                for r in z_starts.values()])
        ws = float(np.max(np.abs(s_all[np.isfinite(s_all)]), initial=2 * math.pi * fs / 4))
        ws = min(ws, math.pi * fs)

    best = None
    costs = {}
    for name, zr in z_starts.items():
        zr = _reflect(zr, True)
        zr = np.where(np.abs(zr) < 1e-9, 1e-9, zr)
        if discrete:
            roots = zr
        else:  # s = log(z) / dt; a negative real z (no continuous equivalent): a real pole
            real = np.abs(zr.imag) <= 1e-12 * np.abs(zr)
            roots = np.where(real, np.log(np.abs(zr)) + 0j, np.log(zr.astype(complex))) / dt
        th0, lo, hi, names, n_pairs, n_real = _theta_from_roots(roots, discrete, ws)
        model = _OEModel(n_pairs, n_real, n_zeros, discrete, dt, ws)

        def resid(th, model=model):
            Phi = model.basis(th, u, est_x0)
            c = np.linalg.lstsq(Phi, y, rcond=None)[0]
            return Phi @ c - y

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                sol = least_squares(resid, th0, bounds=(lo, hi), x_scale="jac",
                                    method="trf", max_nfev=max_nfev or 100 * (th0.size + 1),
                                    ftol=1e-12, xtol=1e-12, gtol=1e-12)
        except (np.linalg.LinAlgError, ValueError):
            continue  # a degenerate start (non-finite simulation): the others remain
        if not np.isfinite(sol.cost):
            continue
        costs[name] = float(sol.cost)
        if best is None or sol.cost < best[0].cost:
            best = (sol, model, names, lo, hi)
    if best is None:
        raise InputError("the output-error fit failed from every start (the record does "
                         "not determine a model of this order)")
    sol, model, names, lo, hi = best
    theta = sol.x
    Phi = model.basis(theta, u, est_x0)
    c = np.linalg.lstsq(Phi, y, rcond=None)[0]
    ym = Phi @ c
    r = y - ym
    b, x0 = c[: model.nb], c[model.nb:]

    # Jacobian of the simulated output in (b, theta, x0): linear parts are Phi's columns,
    # the poles' by central differences of Phi(theta) c at fixed c
    Jt = np.empty((u.size, theta.size))
    for k in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[k]))
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        Jt[:, k] = (model.basis(tp, u, est_x0) @ c - model.basis(tm, u, est_x0) @ c) / (2 * h)
    J = np.hstack([Phi[:, : model.nb], Jt, Phi[:, model.nb:]])
    N = u.size
    L = cov_lags if cov_lags is not None else min(N // 8, int(math.ceil(4 * N ** (1 / 3))))
    dof = max(1, N - J.shape[1])
    cov_full = _hac_sandwich(J, r, max(0, int(L))) * N / dof
    nb = model.nb
    C_th = cov_full[nb: nb + theta.size, nb: nb + theta.size]
    modes = _modes(model, theta, C_th, level)
    num, den = model.physical(theta, b)
    poles = np.roots(den)
    zeros = np.roots(num) if num.size > 1 else np.zeros(0, complex)
    real_poles = []
    for p_ in theta[2 * model.n_pairs:]:
        real_poles.append((math.log(p_) / dt if p_ > 0 else complex(np.log(complex(p_))) / dt)
                          if discrete else -p_ * ws)
    params = np.concatenate([b, theta])
    cov = cov_full[: nb + theta.size, : nb + theta.size]
    fitp = float(100 * (1 - np.linalg.norm(r) / np.linalg.norm(y - y.mean())))
    converged = bool(sol.status > 0)
    if not converged:
        warnings.warn(f"fit_oe: least squares did not converge in {sol.nfev} evaluations "
                      f"({sol.message})", RuntimeWarning, stacklevel=2)
    chosen = min(costs, key=costs.get)
    return TFFit(np.asarray(num), np.asarray(den), None if not discrete else dt, 0.0, poles,
                 zeros, tuple(modes), np.real_if_close(np.array(real_poles)), params, cov,
                 tuple([f"b{j}" for j in range(nb)] + list(names)), fitp, -r,
                 np.zeros(0), math.nan, converged,
                 "oe", level,
                 {"x0": x0, "initial_state": initial_state, "starts": costs, "start": chosen,
                  "cov_lags": int(L), "noise_std": float(np.sqrt(r @ r / dof)),
                  "n_samples": int(N), "w_scale": ws, "hold": "zoh", "warnings": ()})
