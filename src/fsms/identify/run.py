"""One-call workflows behind the CLI commands ``fsms frf``, ``identify`` and ``damping``.

Each reads a data file, runs the estimator and returns a JSON-ready dict (numbers in SI,
frequencies in Hz where named ``*_hz``); an optional plot is written to ``plot``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._deprecation import renamed_band
from ..errors import InputError
from .data import read_record
from .decay import damping_from_decay
from .defaults import FRF_ESTIMATOR, IDENTIFY_ESTIMATOR
from .fit import fit_tf, simulation_fit
from .frf import (
    FRF,
    choose_estimator,
    frf_channels,
    frf_from_record,
    read_measurement,
)
from .frf_io import write_frf
from .plot import plot_decay, plot_frf

__all__ = ["damping_file", "frf_file", "identify_file"]


def _save(fig, plot):
    if plot is not None:
        fig.savefig(plot, dpi=120)  # a pyplot-free Figure: nothing to close


def frf_file(data, input: str, outputs: list[str], *, fs: float | None = None,
             estimator: str = FRF_ESTIMATOR, nperseg: int | None = None, periodic: bool = False,
             period: int | None = None, fmin_hz: float | None = None, fmax_hz: float | None = None,
             out=None, plot=None, columns=None, **deprecated) -> dict:
    """FRFs of ``outputs`` against ``input`` from a data file, on ``fmin_hz``..``fmax_hz``
    (Hz); summary dict.  ``columns`` names the columns of a headerless text file."""
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "frf_file")
    rec = read_record(data, fs, columns=columns)
    frf = frf_from_record(rec, input, outputs, estimator=estimator, nperseg=nperseg,
                          periodic=periodic, period=period, fmin_hz=fmin_hz, fmax_hz=fmax_hz)
    if out is not None:
        write_frf(frf, out)
    if plot is not None:
        _save(plot_frf(frf, title=Path(data).name, outputs="all"), plot)
    d = frf.to_dict()
    d["info"] = frf.error_model.summary() if frf.error_model is not None else {}
    return d


def identify_file(data, input: str | None, output: str | None, poles: int, zeros: int, *,
                  fs: float | None = None, fmin_hz: float | None = None,
                  fmax_hz: float | None = None, discrete: bool = False,
                  periodic: bool | None = None, nperseg: int | None = None,
                  delay: bool = False, estimator: str = IDENTIFY_ESTIMATOR, plot=None,
                  columns=None, gain_unit: str | None = None, phase_unit: str | None = None,
                  **deprecated) -> dict:
    """FRF (whole periods if the input is periodic, else LPM or Welch) -> rational fit -> modes.

    ``estimator`` 'auto' (default): whole periods when the input is periodic, else the
    local polynomial method on the whole record (resolution ``1/T``, no leakage, the
    transient removed) — Welch H1 only when the record is too short for its windows or
    ``nperseg`` asks for Welch.  'LPM' forces the LPM (periodicity is not looked for),
    'H1' / 'H2' / 'Hv' Welch (or whole periods).  ``fit_percent`` is the time-domain fit of
    the model's simulated output to the measured one (periodic steady state for periodic
    data, from rest otherwise).

    ``data`` may also be an FRF file (fsms HDF5, UFF 58 function type 4, a text table of
    ``f`` + gain/phase or re/im; decided by the content): the fit then uses the FRF as it
    is (with its stored error model, or a note that it has none), ``input``/``output``
    name its channels (optional for a single output) and ``fit_percent`` is ``None``.
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "identify_file")
    rec = read_measurement(data, fs, columns=columns, gain_unit=gain_unit,
                           phase_unit=phase_unit)
    if isinstance(rec, FRF):  # an FRF file: no estimation, no time-domain check
        given = {k: v for k, v in (("--estimator", estimator != "auto"),
                                   ("--nperseg", nperseg is not None),
                                   ("--periodic", bool(periodic))) if v}
        if given:
            raise InputError(f"{', '.join(given)}: {Path(data).name} holds an FRF "
                             f"({rec.method}), not a time record: there is nothing to estimate")
        frf = frf_channels(rec, input, None if output is None else [output],
                           Path(data).name)
        input, output = frf.input_name, frf.output_names[0]
        if frf.n_outputs != 1:
            raise InputError(f"{Path(data).name}: the FRF has outputs "
                             f"{', '.join(frf.output_names)}: give --output")
        fit = fit_tf(frf, poles, zeros, fmin_hz=fmin_hz, fmax_hz=fmax_hz, discrete=discrete,
                     delay=delay)
        if plot is not None:
            _save(plot_frf(frf, [fit], title=Path(data).name), plot)
        d = fit.to_dict()
        d.update({"fit_percent": None, "periodic": frf.method == "periodic",
                  "n_lines": int(fit.w.size), "warnings": list(fit.info.get("warnings", ())),
                  "estimator": frf.estimator, "frf_method": frf.method,
                  "fs": frf.fs if np.isfinite(frf.fs) else None, "input": input,
                  "output": output, "source": "frf"})
        return d
    if input is None or output is None:
        raise InputError(f"{Path(data).name} is a time record: give --input and --output "
                         f"(its channels: {', '.join(rec.names)})")
    u, y = rec.signal(input), rec.signal(output)

    estimator, periodic = choose_estimator(u, estimator, nperseg=nperseg, periodic=periodic)
    frf = frf_from_record(rec, input, [output], periodic=periodic, nperseg=nperseg,
                          estimator=estimator)
    fit = fit_tf(frf, poles, zeros, fmin_hz=fmin_hz, fmax_hz=fmax_hz, discrete=discrete,
                 delay=delay)
    if periodic:
        P = frf.error_model.period_samples
        n = frf.error_model.n_periods * P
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
              "fs": rec.fs, "input": input, "output": output, "source": "record"})
    return d


def _fit_percent(y, ym):
    y = np.asarray(y, float)
    return float(100 * (1 - np.linalg.norm(y - ym) / np.linalg.norm(y - y.mean()))), ym


def damping_file(data, signal: str, *, fs: float | None = None, method: str = "nls",
                 n_modes: int = 1, plot=None, columns=None) -> dict:
    """Free-decay damping of one channel of a data file."""
    rec = read_record(data, fs, columns=columns)
    x = rec.signal(signal)
    res = damping_from_decay(x, rec.fs, method=method, n_modes=n_modes)
    if plot is not None:
        _save(plot_decay(x, rec.fs, res, ylabel=f"{signal} [{rec.units.get(signal, '?')}]"),
              plot)
    return res.to_dict()
