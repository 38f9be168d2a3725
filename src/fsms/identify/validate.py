"""Validation of an identified model on a record: fit on held-out data and residual tests.

:func:`validate_model` simulates a fitted model (:class:`~fsms.identify.TFFit`, from the
frequency or the time domain) on a record it was not fitted to and reports

* the **NRMSE fit** ``100 (1 - ||y - y_model|| / ||y - mean(y)||)`` (%), ``y_model`` the
  simulated output from the initial state that best explains the record (linear least
  squares over the free responses: the record need not start at rest) — or from rest;
* the **residual whiteness** test: the residuals' normalized autocorrelation at lags
  ``1..max_lag`` against ``+- z / sqrt(N)`` (what a white sequence stays inside with
  probability ``level`` at each lag), and the Ljung-Box portmanteau statistic with its
  chi-square p-value;
* the **input-residual cross-correlation** test at lags ``-max_lag..max_lag`` against
  ``+- z sqrt(P / N)``, ``P = sum_k r_uu(k) r_ee(k)`` (Ljung, *System Identification*,
  sec. 16.6: the bound holds for coloured input and residuals); correlation at positive
  lags (input leads) means unmodelled dynamics.

Every percentage carries the name of its metric (``metric`` in the dictionaries).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal as sg
from scipy.stats import chi2, norm

from ..errors import InputError
from .data import check_fs
from .fit import TFFit
from .oe import sampled_filter, simulate_from_state

__all__ = ["Validation", "cross_correlation_test", "nrmse_percent", "steady_state_fit",
           "validate_model", "whiteness_test"]

#: the names the outputs give their percentages
METRIC_SIM = "NRMSE fit of the simulated output, initial state estimated"
METRIC_SIM_REST = "NRMSE fit of the simulated output from rest"
METRIC_STEADY = "NRMSE fit of the periodic steady-state output"


def nrmse_percent(y, y_model) -> float:
    """``100 (1 - ||y - y_model|| / ||y - mean(y)||)``: 100 is exact, 0 is the mean."""
    y, ym = np.asarray(y, float), np.asarray(y_model, float)
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        raise InputError("the output is constant: the NRMSE fit is undefined")
    return float(100 * (1 - np.linalg.norm(y - ym) / den))


def _xcorr(a, b, max_lag: int) -> np.ndarray:
    """``r_ab(k) = sum_t a(t + k) b(t) / N`` for ``k = -max_lag..max_lag`` (means removed)."""
    a, b = a - a.mean(), b - b.mean()
    N = a.size
    full = sg.correlate(a, b, mode="full", method="fft") / N  # lag k at index N - 1 + k
    return full[N - 1 - max_lag: N + max_lag]


def whiteness_test(e, *, max_lag: int = 25, level: float = 0.99) -> dict:
    """Autocorrelation test of residuals ``e`` for whiteness.

    Returns ``lags`` (1..max_lag), ``r`` (normalized autocorrelation), ``bound``
    (``z_level / sqrt(N)``), ``n_outside``, the Ljung-Box ``q`` and its ``p_value``, and
    ``white``: no lag outside the bound beyond what chance allows (at most ``(1 - level)
    max_lag`` rounded up) and ``p_value >= 1 - level``.
    """
    e = np.ravel(np.asarray(e, float))
    N = e.size
    max_lag = _check_lag(max_lag, N)
    r = _xcorr(e, e, max_lag)
    r = r[max_lag + 1:] / r[max_lag] if r[max_lag] > 0 else np.zeros(max_lag)
    bound = float(norm.ppf(0.5 + level / 2) / math.sqrt(N))
    k = np.arange(1, max_lag + 1)
    q = float(N * (N + 2) * np.sum(r**2 / (N - k)))
    p = float(chi2.sf(q, max_lag))
    n_out = int(np.sum(np.abs(r) > bound))
    allowed = math.ceil((1 - level) * max_lag)
    return {"lags": k.tolist(), "r": r.tolist(), "bound": bound, "level": level,
            "n_outside": n_out, "ljung_box_q": q, "p_value": p,
            "white": bool(n_out <= allowed and p >= 1 - level)}


def cross_correlation_test(u, e, *, max_lag: int = 25, level: float = 0.99) -> dict:
    """Input-residual cross-correlation test (independence of residuals and past input).

    ``r(k)`` is the normalized cross-correlation of ``e(t + k)`` with ``u(t)`` for ``k =
    -max_lag..max_lag``; ``bound`` ``z_level sqrt(P / N)`` with ``P = sum_k rho_uu(k)
    rho_ee(k)``.  ``independent``: at most ``(1 - level)`` of the lags outside.
    """
    u, e = np.ravel(np.asarray(u, float)), np.ravel(np.asarray(e, float))
    if u.size != e.size:
        raise InputError(f"u and e must have the same length (got {u.size} and {e.size})")
    N = e.size
    max_lag = _check_lag(max_lag, N)
    su, se = float(np.std(u)), float(np.std(e))
    if su == 0 or se == 0:
        raise InputError("the input or the residuals are constant: no correlation test")
    r = _xcorr(e, u, max_lag) / (su * se)
    # P over the lags where the autocorrelations are estimated (both decay for stable data)
    ruu = _xcorr(u, u, max_lag) / su**2
    ree = _xcorr(e, e, max_lag) / se**2
    P = max(float(np.sum(ruu * ree)), 1.0 / (2 * max_lag + 1))
    bound = float(norm.ppf(0.5 + level / 2) * math.sqrt(P / N))
    n_out = int(np.sum(np.abs(r) > bound))
    allowed = math.ceil((1 - level) * r.size)
    return {"lags": list(range(-max_lag, max_lag + 1)), "r": r.tolist(), "bound": bound,
            "level": level, "n_outside": n_out, "independent": bool(n_out <= allowed)}


def _check_lag(max_lag, N: int) -> int:
    max_lag = int(max_lag)
    if not 1 <= max_lag < N // 2:
        raise InputError(f"max_lag must be between 1 and {N // 2 - 1} for {N} samples "
                         f"(got {max_lag})")
    return max_lag


def steady_state_fit(fit: TFFit, u, y, fs: float) -> tuple[float, np.ndarray]:
    """``(NRMSE %, y_model)`` of the periodic steady state: ``u`` is taken as one period
    (or whole periods) and each DFT line passes through the sampled model's response."""
    u, y = np.asarray(u, float), np.asarray(y, float)
    b, a = sampled_filter(fit, fs)
    n = u.size
    U = np.fft.rfft(u)
    _, G = sg.freqz(b, a, worN=2 * np.pi * np.fft.rfftfreq(n))
    ym = np.fft.irfft(G * U, n)
    return nrmse_percent(y, ym), ym


@dataclass(frozen=True)
class Validation:
    """The model's fit on a record and the residual tests (see the module docstring)."""

    fit_percent: float
    metric: str
    residuals: np.ndarray = field(repr=False)
    y_model: np.ndarray = field(repr=False)
    whiteness: dict = field(repr=False)
    cross_correlation: dict = field(repr=False)
    initial_state: str = "estimate"
    n_samples: int = 0

    def to_dict(self) -> dict:
        w, x = self.whiteness, self.cross_correlation
        return {"fit_percent": self.fit_percent, "metric": self.metric,
                "initial_state": self.initial_state, "n_samples": self.n_samples,
                "whiteness": {k: w[k] for k in ("bound", "level", "n_outside", "ljung_box_q",
                                                "p_value", "white")}
                | {"max_abs_r": float(np.max(np.abs(w["r"])))},
                "cross_correlation": {k: x[k] for k in ("bound", "level", "n_outside",
                                                        "independent")}
                | {"max_abs_r": float(np.max(np.abs(x["r"])))}}


def validate_model(fit: TFFit, u, y, fs: float, *, initial_state: str = "estimate",
                   max_lag: int = 25, level: float = 0.99) -> Validation:
    """Simulate ``fit`` on the record ``(u, y)`` and test what it leaves unexplained.

    ``initial_state`` 'estimate' (default) or 'zero' (from rest); ``max_lag`` and ``level``
    of the residual tests (99 % bounds per lag by default).
    """
    fs = check_fs(fs)
    u, y = np.ravel(np.asarray(u, float)), np.ravel(np.asarray(y, float))
    if u.size != y.size:
        raise InputError(f"u and y must have the same length (got {u.size} and {y.size})")
    ym, _ = simulate_from_state(fit, u, y, fs, initial_state=initial_state)
    e = y - ym
    lag = min(int(max_lag), max(1, u.size // 4))
    return Validation(nrmse_percent(y, ym),
                      METRIC_SIM if initial_state == "estimate" else METRIC_SIM_REST, e, ym,
                      whiteness_test(e, max_lag=lag, level=level),
                      cross_correlation_test(u, e, max_lag=lag, level=level),
                      initial_state, int(u.size))
