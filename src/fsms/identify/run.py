"""One-call workflows behind the CLI commands ``fsms frf``, ``identify`` and ``damping``.

Each reads a data file, runs the estimator and returns a JSON-ready dict (numbers in SI,
frequencies in Hz where named ``*_hz``); an optional plot is written to ``plot``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._deprecation import renamed_band
from ..errors import InputError
from .data import read_record, write_frf
from .decay import damping_from_decay
from .fit import fit_tf, simulation_fit
from .frf import ESTIMATORS, canonical_estimator, detect_period, frf_from_record
from .order import select_order
from .plot import plot_decay, plot_frf

__all__ = ["damping_file", "frf_file", "identify_file"]


def _save(fig, plot):
    if plot is not None:
        fig.savefig(plot, dpi=120)  # a pyplot-free Figure: nothing to close


def frf_file(data, input: str, outputs: list[str], *, fs: float | None = None,
             estimator: str = "H1", nperseg: int | None = None, periodic: bool = False,
             period: int | None = None, fmin_hz: float | None = None, fmax_hz: float | None = None,
             out=None, plot=None, **deprecated) -> dict:
    """FRFs of ``outputs`` against ``input`` from a data file; summary dict."""
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "frf_file")
    rec = read_record(data, fs)
    frf = frf_from_record(rec, input, outputs, estimator=estimator, nperseg=nperseg,
                          periodic=periodic, period=period, fmin_hz=fmin_hz, fmax_hz=fmax_hz)
    if out is not None:
        write_frf(frf, out)
    if plot is not None:
        _save(plot_frf(frf, title=Path(data).name, outputs="all"), plot)
    d = frf.to_dict()
    d["info"] = {k: v for k, v in frf.info.items() if k in ("nperseg", "noverlap",
                                                            "n_segments", "period_samples",
                                                            "n_periods", "noise_from")}
    return d


def identify_file(data, input: str, output: str, poles: int | str, zeros: int | str | None,
                  *,
                  fs: float | None = None, fmin_hz: float | None = None,
                  fmax_hz: float | None = None, discrete: bool = False,
                  periodic: bool | None = None, nperseg: int | None = None,
                  delay: bool = False, estimator: str = "auto", plot=None, **deprecated) -> dict:
    """FRF (whole periods if the input is periodic, else LPM or Welch) -> rational fit -> modes.

    ``estimator`` 'auto' (default): whole periods when the input is periodic, else the
    local polynomial method on the whole record (resolution ``1/T``, no leakage, the
    transient removed) — Welch H1 only when the record is too short for its windows or
    ``nperseg`` asks for Welch.  'LPM' forces the LPM (periodicity is not looked for),
    'H1' / 'H2' / 'Hv' Welch (or whole periods).  ``fit_percent`` is the time-domain fit of
    the model's simulated output to the measured one (periodic steady state for periodic
    data, from rest otherwise).

    ``poles='auto'`` chooses the order by stabilization (:func:`~fsms.identify.order.
    select_order`; ``zeros`` then ``None`` or 'auto': as many zeros as poles in discrete
    time, one fewer in continuous time); the choice and why are in ``d['order']``.
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "identify_file")
    rec = read_record(data, fs)
    u, y = rec.signal(input), rec.signal(output)

    estimator = canonical_estimator(estimator, ("auto",) + ESTIMATORS)
    if periodic is None:
        periodic = estimator != "LPM" and _is_periodic(u)
    if estimator == "auto":
        # random record: the LPM needs a few dozen lines in the fitted band; else Welch
        estimator = "H1" if periodic or nperseg is not None or u.size // 2 < 64 else "LPM"
    frf = frf_from_record(rec, input, [output], periodic=periodic, nperseg=nperseg,
                          estimator=estimator)
    order = None
    if poles == "auto":
        if zeros not in (None, "auto"):
            raise InputError("with --n-poles auto the zeros follow the poles (as many in "
                             "discrete time, one fewer in continuous time): leave out "
                             "--n-zeros")
        order = select_order(frf, fmin_hz=fmin_hz, fmax_hz=fmax_hz, discrete=discrete,
                             delay=delay)
        fit, poles, zeros = order.fit, order.n_poles, order.n_zeros
    else:
        fit = fit_tf(frf, poles, zeros, fmin_hz=fmin_hz, fmax_hz=fmax_hz, discrete=discrete,
                     delay=delay)
    if periodic:
        P = frf.info["period_samples"]
        n = frf.info["n_periods"] * P
        fp, ym = simulation_fit(fit, u[:P], np.mean(y[:n].reshape(-1, P), axis=0), rec.fs,
                                periodic=True)
        fp, _ = _fit_percent(y[:n], np.tile(ym, n // P))
    else:
        fp, ym = simulation_fit(fit, u, y, rec.fs)
    if plot is not None:
        _save(plot_frf(frf, [fit], title=Path(data).name), plot)
    d = fit.to_dict()
    d.update({"fit_percent": fp, "periodic": bool(periodic), "n_lines": int(fit.w.size),
              "warnings": list(fit.info.get("warnings", ())),
              "estimator": frf.estimator, "frf_method": frf.method,
              "fs": rec.fs, "input": input, "output": output,
              "n_poles": int(poles), "n_zeros": int(zeros)})
    if order is not None:
        d["order"] = order.to_dict()
    return d


def _is_periodic(u) -> bool:
    try:
        detect_period(u)
    except ValueError:
        return False
    return True


def _fit_percent(y, ym):
    y = np.asarray(y, float)
    return float(100 * (1 - np.linalg.norm(y - ym) / np.linalg.norm(y - y.mean()))), ym


def damping_file(data, signal: str, *, fs: float | None = None, method: str = "nls",
                 n_modes: int = 1, plot=None) -> dict:
    """Free-decay damping of one channel of a data file."""
    rec = read_record(data, fs)
    x = rec.signal(signal)
    res = damping_from_decay(x, rec.fs, method=method, n_modes=n_modes)
    if plot is not None:
        _save(plot_decay(x, rec.fs, res, ylabel=f"{signal} [{rec.units.get(signal, '?')}]"),
              plot)
    return res.to_dict()
