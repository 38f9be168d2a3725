"""Damping from free decays (paper Figs. 8-9: zeta = 0.018 open loop, 0.038 controlled).

:func:`damping_from_decay` finds where the decay starts and where it sinks into the noise
(:func:`detect_decay_start`), then estimates frequency and damping by

* ``logdec`` -- logarithmic decrement: straight line through ``ln|peak|`` of every half
  cycle (``delta`` per cycle, ``zeta = delta / sqrt(4 pi**2 + delta**2)``);
* ``hilbert`` -- straight lines through the log-envelope and the unwrapped phase of the
  analytic signal (``-sigma`` and ``omega_d``);
* ``nls`` -- nonlinear least squares of damped sinusoids ``A exp(-sigma t) cos(w_d t + phi)``
  (started from the matrix pencil);
* ``pencil`` -- the matrix pencil method (Hua & Sarkar 1990) for several modes, refined by
  multi-mode nonlinear least squares (intervals from its covariance).

Intervals: Student-t from the line fits (degrees of freedom reduced for the correlation of
the residuals), or ``s**2 (J'J)^-1`` from the nonlinear fits, at ``level`` (0.90).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg as sl
from scipy.optimize import least_squares

from ..errors import DataError, InputError
from .data import check_fs
from .modal import Mode

__all__ = ["DECAY_METHODS", "DecayFit", "damping_from_decay", "detect_decay_start"]

DECAY_METHODS = ("logdec", "hilbert", "nls", "pencil")


@dataclass(frozen=True)
class DecayFit:
    """Modes found in a free decay and where the decay was taken from.

    ``modes`` are :class:`Mode` objects (omega in rad/s, zeta, intervals at ``level``);
    ``amplitudes`` are the initial amplitudes at ``start``; ``model`` is the fitted decay
    over ``[start, stop)`` (for plots).
    """

    modes: tuple[Mode, ...]
    amplitudes: np.ndarray
    method: str
    start: int
    stop: int
    fs: float
    model: np.ndarray
    noise_std: float

    def to_dict(self) -> dict:
        return {"modes": [m.to_dict() for m in self.modes], "method": self.method,
                "start_s": self.start / self.fs, "stop_s": self.stop / self.fs,
                "amplitudes": [float(a) for a in self.amplitudes]}


def _zeta(sigma: float, wd: float) -> float:
    return sigma / math.hypot(sigma, wd)


def _zeta_grad(sigma: float, wd: float) -> np.ndarray:
    r3 = math.hypot(sigma, wd) ** 3
    return np.array([wd * wd / r3, -sigma * wd / r3])  # d zeta / d(sigma, wd)


def _mode_from(sigma, wd, cov2, level, dof=math.inf) -> Mode:
    """Mode from (sigma, omega_d) and their 2x2 covariance (delta method)."""
    wn = math.hypot(sigma, wd)
    gz = _zeta_grad(sigma, wd)
    gw = np.array([sigma / wn, wd / wn])
    return Mode(wn, _zeta(sigma, wd), float(math.sqrt(max(gw @ cov2 @ gw, 0.0))),
                float(math.sqrt(max(gz @ cov2 @ gz, 0.0))), level, dof)


def _noise_std(x: np.ndarray) -> float:
    """Broadband noise level from the first differences (robust to the decay itself)."""
    d = np.diff(x)
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2))


def _analytic(x: np.ndarray) -> np.ndarray:
    """The analytic signal x + i H[x] by its definition through the FFT (what
    ``scipy.signal.hilbert`` returns): the decay fits need only this of scipy.signal, whose
    import costs about a second of every ``fsms control`` run (decision PERF16d)."""
    n = x.size
    h = np.zeros(n)
    h[0] = 1.0
    if n % 2 == 0:
        h[n // 2] = 1.0
        h[1:n // 2] = 2.0
    else:
        h[1:(n + 1) // 2] = 2.0
    return np.fft.ifft(np.fft.fft(x) * h)


def detect_decay_start(x, fs: float, *, threshold: float = 5.0) -> tuple[int, int, float]:
    """``(start, stop, noise_std)`` of the free decay in ``x``.

    ``start`` is the first extreme after the envelope's maximum (the end of the impulse);
    ``stop`` the first sample after which the smoothed envelope stays below ``threshold``
    times the noise level (estimated from the pre-trigger part if there is one, else from
    the record's tail).
    """
    fs = check_fs(fs)
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 16:
        raise InputError(f"the decay record needs at least 16 samples (got {x.size})")
    bad = ~np.isfinite(x)
    if bad.any():
        raise InputError(f"the decay record has {int(bad.sum())} NaN/inf samples")
    if np.ptp(x) == 0:
        raise InputError("the decay record is constant: no decay to analyse")
    xc = x - np.median(x[-max(8, x.size // 10):])
    env = np.abs(_analytic(xc))
    i_max = int(np.argmax(env))
    # noise: before the impulse if there is room, else the last tenth of the record
    onset = int(np.argmax(env > 0.2 * env[i_max]))
    pre = xc[: max(0, onset - 8)]
    tail = xc[-max(16, x.size // 10):]
    noise = float(np.std(pre)) if pre.size >= 32 else min(float(np.std(tail)),
                                                          _noise_std(xc) * 4)
    noise = max(noise, 1e-12 * float(np.max(np.abs(xc))))
    # smooth the envelope over ~ one period of the dominant frequency
    seg = xc[i_max:]
    spec = np.abs(np.fft.rfft(seg * np.hanning(seg.size), 4 * seg.size))
    spec[0] = 0
    f_peak = float(np.argmax(spec)) * fs / (4 * seg.size)
    period = int(round(fs / f_peak)) if f_peak > 0 else 8
    k = max(1, period)
    sm = np.convolve(env, np.ones(k) / k, mode="same")
    above = np.nonzero(sm[i_max:] > threshold * noise)[0]
    stop = i_max + (int(above[-1]) + 1 if above.size else seg.size)
    stop = min(stop, x.size)
    # start at the largest extreme within one period of the onset (the first one for a decay)
    w = xc[onset: onset + period + 1]
    start = onset + int(np.argmax(np.abs(w)))
    if stop - start < 16:
        raise InputError("the decay is too short above the noise (fewer than 16 samples); "
                         "check the record or lower the threshold")
    return start, stop, noise


#: a free decay's envelope over the second half of the analysed part stays below this
#: fraction of its starting amplitude (see :func:`_check_free_decay`)
FREE_DECAY_RATIO = 0.8
#: ... or its log-envelope stays within this (std) of a straight line (a free vibration)
ENVELOPE_SPREAD = 0.2
#: ... judged on records of at least this many cycles (a shorter one passes unjudged)
MIN_PERIODS = 8


def _check_free_decay(seg: np.ndarray, fs: float) -> None:
    """Refuse a record that is not a free decay (a forced or noise response).

    Every estimator here fits a decaying sinusoid and returns a damping ratio -- with a tight
    interval -- whatever the record is: a random response (a structure driven by noise) gives
    a confident zeta near zero, of either sign.  A free decay starts at its largest amplitude
    and decays: the envelope over the second half of the part analysed stays well below the
    starting amplitude; an undamped or growing free vibration at least has a smooth
    exponential envelope.  A record whose amplitude comes back to (or above)
    FREE_DECAY_RATIO of the start with a wandering envelope is not one.  Records shorter
    than MIN_PERIODS cycles are not judged."""
    n = seg.size
    f0 = _dominant_freq(seg, fs)
    period = max(1, int(round(fs / f0)))
    if n < MIN_PERIODS * period:
        return  # too few cycles to tell a decay from a wandering envelope
    env = np.abs(_analytic(seg))
    k = min(period, max(1, n // 8))  # smooth over ~ one period (the envelope's ripple)
    sm = np.convolve(env, np.ones(k) / k, mode="same")
    a0 = float(np.max(sm[: max(k, n // 16)]))
    a2 = float(np.max(sm[n // 2: max(n // 2 + 1, n - k // 2)]))
    if a0 > 0 and a2 < FREE_DECAY_RATIO * a0:
        return  # it decays
    # no decay: an undamped (or growing) free vibration still has a smooth envelope,
    # exp(-sigma t) -- a straight log-envelope -- while a random response's envelope wanders
    # (Rayleigh-distributed, log-std ~0.5 over times of 1 / (zeta omega))
    i = np.arange(k, max(k + 2, n - k))
    ly = np.log(np.maximum(sm[i], 1e-300))
    resid = ly - np.polyval(np.polyfit(i, ly, 1), i)
    if a0 > 0 and float(np.std(resid)) < ENVELOPE_SPREAD:
        return
    raise DataError(f"the record is not a free decay: its amplitude over the second half "
                    f"is {a2 / a0 if a0 > 0 else math.inf:.2f} x the starting one and its "
                    "envelope wanders (a forced or noise response?); damping needs a decay "
                    "after an impulse or a release")


def _line_fit(tt: np.ndarray, yy: np.ndarray, level: float):
    """Slope, intercept, slope sd and dof of a straight line; dof reduced for correlation."""
    A = np.vstack([tt, np.ones_like(tt)]).T
    coef, *_ = np.linalg.lstsq(A, yy, rcond=None)
    r = yy - A @ coef
    n = tt.size
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if n > 4 and np.std(r) > 0 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    n_eff = max(3.0, n * (1 - rho) / (1 + rho))
    s2 = float(r @ r / max(1, n - 2))
    cov = s2 * np.linalg.inv(A.T @ A) * (n / n_eff)
    return coef[0], coef[1], math.sqrt(cov[0, 0]), n_eff - 2


def _logdec(x, fs, level, noise):
    f0 = _dominant_freq(x, fs)
    half = fs / (2 * f0)  # samples per half cycle
    from scipy.signal import find_peaks  # lazy: scipy.signal takes ~1 s to import

    pk, _ = find_peaks(np.abs(x), distance=max(1, int(0.8 * half)))
    # peaks well above the noise only: near the noise floor max(|signal + noise|) is biased up
    pk = pk[np.abs(x[pk]) > 10 * noise]
    h = max(1, int(round(half / 8)))
    tpk, apk = [], []
    for i in pk:
        if h <= i < x.size - h:  # least-squares parabola through +-h samples around the peak
            k = np.arange(-h, h + 1)
            c2, c1, c0 = np.polyfit(k, np.abs(x[i - h: i + h + 1]), 2)
            d = -c1 / (2 * c2) if c2 < 0 else 0.0
            d = float(np.clip(d, -h, h))
            tpk.append((i + d) / fs)
            apk.append(c0 + c1 * d + c2 * d * d)
    if len(tpk) < 4:
        raise InputError("logdec: fewer than 4 peaks above the noise; use a longer decay "
                         "or another method")
    tpk, apk = np.array(tpk), np.array(apk)
    n_half = np.round((tpk - tpk[0]) * 2 * f0)  # half-cycle index
    slope, _, sd, dof = _line_fit(n_half / 2, np.log(apk), level)
    delta = -slope
    # frequency from the peak times: t = n_half / (2 f_d)
    sl_t, _, sd_t, _ = _line_fit(n_half, tpk, level)
    fd = 1 / (2 * sl_t)
    sd_fd = sd_t / (2 * sl_t**2)
    wd = 2 * math.pi * fd
    sigma = delta * fd
    cov = np.diag([(sd * fd) ** 2, (2 * math.pi * sd_fd) ** 2])
    mode = _mode_from(sigma, wd, cov, level, dof)
    return [mode], np.array([apk[0]]), None


def _dominant_freq(x, fs):
    n = x.size
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n), 8 * n))
    spec[0] = 0
    k = int(np.argmax(spec))
    return max(k, 1) * fs / (8 * n)


def _hilbert(x, fs, level):
    n = x.size
    a = _analytic(x)
    trim = max(2, n // 10)
    tt = np.arange(n)[trim:-trim] / fs
    env = np.abs(a)[trim:-trim]
    ph = np.unwrap(np.angle(a))[trim:-trim]
    if tt.size < 8:
        raise InputError("hilbert: decay too short")
    s_env, c_env, sd_env, dof = _line_fit(tt, np.log(env), level)
    wd, _, sd_wd, _ = _line_fit(tt, ph, level)
    sigma = -s_env
    cov = np.diag([sd_env**2, sd_wd**2])
    return [_mode_from(sigma, abs(wd), cov, level, dof)], np.array([math.exp(c_env)]), None


def _damped(p, tt, n_modes):
    y = np.full(tt.shape, p[-1])
    for m in range(n_modes):
        A, sig, wd, ph = p[4 * m: 4 * m + 4]
        y += A * np.exp(-sig * tt) * np.cos(wd * tt + ph)
    return y


def _damped_jac(p, tt, n_modes):
    J = np.empty((tt.size, p.size))
    for m in range(n_modes):
        A, sig, wd, ph = p[4 * m: 4 * m + 4]
        e = np.exp(-sig * tt)
        c, s = np.cos(wd * tt + ph), np.sin(wd * tt + ph)
        J[:, 4 * m] = e * c
        J[:, 4 * m + 1] = -A * tt * e * c
        J[:, 4 * m + 2] = -A * tt * e * s
        J[:, 4 * m + 3] = -A * e * s
    J[:, -1] = 1.0
    return J


def _nls(x, fs, level, init: list[tuple[float, float, float, float]], max_nfev=None):
    tt = np.arange(x.size) / fs
    n_modes = len(init)
    p0 = np.array([v for mode in init for v in mode] + [0.0])
    lo = np.array([-np.inf, 0.0, 0.0, -np.inf] * n_modes + [-np.inf])
    hi = np.array([np.inf, np.inf, math.pi * fs, np.inf] * n_modes + [np.inf])
    p0 = np.clip(p0, lo + 1e-12, hi - 1e-12)
    sol = least_squares(lambda p: _damped(p, tt, n_modes) - x, p0,
                        jac=lambda p: _damped_jac(p, tt, n_modes), bounds=(lo, hi),
                        x_scale="jac", method="trf", max_nfev=max_nfev or 200 * p0.size)
    if sol.status <= 0:
        warnings.warn(f"damping_from_decay: nonlinear least squares did not converge "
                      f"({sol.message})", RuntimeWarning, stacklevel=3)
    p = sol.x
    r = sol.fun
    J = _damped_jac(p, tt, n_modes)
    dof = max(1, x.size - p.size)
    cov = float(r @ r / dof) * np.linalg.pinv(J.T @ J)
    modes, amps = [], []
    for m in range(n_modes):
        A, sig, wd, _ = p[4 * m: 4 * m + 4]
        c2 = cov[4 * m + 1: 4 * m + 3, 4 * m + 1: 4 * m + 3]
        modes.append(_mode_from(sig, wd, c2, level))
        amps.append(abs(A))
    order = np.argsort([m.omega for m in modes])
    return ([modes[i] for i in order], np.array(amps)[order], _damped(p, tt, n_modes))


#: largest Hankel-matrix width of the matrix pencil (its eigenproblem costs L^3)
PENCIL_MAX_COLUMNS = 512


def _pencil(x, fs, n_modes: int):
    """Matrix pencil poles; returns [(A, sigma, omega_d, phase)] per mode."""
    n0 = x.size
    f_max = 0.45 * fs
    q = max(1, n0 // 800)
    while q > 1 and fs / q < 4 * _dominant_freq(x, fs):
        q -= 1
    xd = x[::q]
    fsd = fs / q
    n = xd.size
    # the pencil only starts the least-squares fit: a Hankel matrix of PENCIL_MAX_COLUMNS
    # columns resolves a few modes, and the eigenproblem grows as its cube
    L = min(n // 3, PENCIL_MAX_COLUMNS)
    Y = np.lib.stride_tricks.sliding_window_view(xd, L + 1)
    M = min(2 * n_modes + 1, L + 1)  # + 1 for an offset / noise pole
    # dominant right singular vectors of the Hankel matrix = top eigenvectors of Y'Y (only
    # those M are computed: LAPACK's SVD or a full eigh is far slower here)
    _, V = sl.eigh(Y.T @ Y, subset_by_index=[L + 1 - M, L])  # ascending
    V = V[:, ::-1]
    V1, V2 = V[:-1], V[1:]
    z = np.linalg.eigvals(np.linalg.pinv(V1) @ V2)
    s = np.log(z.astype(complex)) * fsd
    cand = [si for si in s if si.imag > 0 and si.imag < 2 * math.pi * f_max]
    if len(cand) < n_modes:
        raise InputError(f"pencil: found {len(cand)} oscillating poles, fewer than "
                         f"n_modes={n_modes}")
    # amplitudes by linear least squares on the full-rate record, keep the strongest
    tt = np.arange(n0) / fs
    B = np.exp(np.outer(tt, np.array(cand)))
    B = np.hstack([B.real, -B.imag])
    coef = np.linalg.lstsq(B, x, rcond=None)[0]
    k = len(cand)
    amp = np.hypot(coef[:k], coef[k:])
    keep = np.argsort(amp)[::-1][:n_modes]
    return [(float(amp[i]), float(max(-cand[i].real, 1e-9)), float(cand[i].imag),
             float(math.atan2(coef[k + i], coef[i]))) for i in keep]


def damping_from_decay(x, fs: float, *, method: str = "nls", n_modes: int = 1,
                       start: int | None = None, stop: int | None = None,
                       level: float = 0.90, max_nfev: int | None = None) -> DecayFit:
    """Frequencies and damping ratios of a free decay.

    Parameters
    ----------
    x : (n,) array
        The recorded decay (any units); may contain pre-trigger samples.
    fs : float
        Sampling rate in Hz.
    method : {'logdec', 'hilbert', 'nls', 'pencil'}
        See the module docstring; ``pencil`` is the multi-mode method.
    n_modes : int
        Modes to fit (``pencil`` and ``nls``; ``logdec``/``hilbert`` are single-mode).
    start, stop : int, optional
        Sample range of the decay (default: detected).
    level : float
        Confidence level of the intervals.

    Returns
    -------
    DecayFit
    """
    fs = check_fs(fs)
    if method not in DECAY_METHODS:
        raise InputError(f"method must be one of {', '.join(DECAY_METHODS)} (got {method!r})")
    n_modes = int(n_modes)
    if n_modes < 1:
        raise InputError(f"n_modes must be >= 1 (got {n_modes})")
    if n_modes > 1 and method in ("logdec", "hilbert"):
        raise InputError(f"method '{method}' is single-mode; use 'pencil' or 'nls' for "
                         f"n_modes={n_modes}")
    x = np.asarray(x, dtype=float)
    s0, s1, noise = detect_decay_start(x, fs)
    start = s0 if start is None else int(start)
    stop = s1 if stop is None else int(stop)
    if not 0 <= start < stop <= x.size or stop - start < 16:
        raise InputError(f"start/stop must give at least 16 samples inside the record "
                         f"(got {start}..{stop} of {x.size})")
    xc = x - np.median(x[-max(8, x.size // 10):]) if stop < x.size else x - 0.0
    seg = xc[start:stop]
    _check_free_decay(seg, fs)
    model = None
    if method == "logdec":
        modes, amps, _ = _logdec(seg, fs, level, noise)
    elif method == "hilbert":
        modes, amps, _ = _hilbert(seg, fs, level)
    else:
        # start values from the matrix pencil (robust at low SNR); Hilbert if it fails
        try:
            init = _pencil(seg, fs, n_modes)
        except (ValueError, np.linalg.LinAlgError):
            if method == "pencil" or n_modes > 1:
                raise
            (m0,), (a0,), _ = _hilbert(seg, fs, level)
            sig0 = m0.zeta * m0.omega
            wd0 = m0.omega * math.sqrt(max(1 - m0.zeta**2, 1e-12))
            init = [(seg[0], sig0, wd0, 0.0)]
        modes, amps, model = _nls(seg, fs, level, init, max_nfev)
    if model is None:
        tt = np.arange(seg.size) / fs
        m = modes[0]
        sig = m.zeta * m.omega
        env = amps[0] * np.exp(-sig * tt)
        model = env
    return DecayFit(tuple(modes), np.asarray(amps, dtype=float), method, start, stop, fs,
                    np.asarray(model), noise)
