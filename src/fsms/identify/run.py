"""One-call workflows behind the CLI commands ``fsms frf``, ``identify`` and ``damping``.

Each reads a data file, runs the estimator and returns a JSON-ready dict (numbers in SI,
frequencies in Hz where named ``*_hz``); an optional plot is written to ``plot``.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from .._deprecation import renamed_band
from ..errors import DataError, InputError
from .data import Record, read_record
from .decay import damping_from_decay
from .defaults import FRF_ESTIMATOR, IDENTIFY_ESTIMATOR
from .fit import fit_tf, simulation_fit
from .frf import (
    FRF,
    _is_periodic,
    choose_estimator,
    frf_channels,
    frf_from_record,
    read_measurement,
)
from .frf_io import write_frf
from .oe import fit_oe
from .order import select_order
from .plot import plot_decay, plot_frf
from .validate import METRIC_SIM, METRIC_SIM_REST, METRIC_STEADY, steady_state_fit, validate_model

__all__ = ["choose_method", "damping_file", "frf_file", "identify_file"]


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


def identify_file(data, input: str | None, output: str | None, poles: int | str,
                  zeros: int | str | None, *,
                  fs: float | None = None, fmin_hz: float | None = None,
                  fmax_hz: float | None = None, discrete: bool = False,
                  periodic: bool | None = None, nperseg: int | None = None,
                  delay: bool = False, estimator: str = IDENTIFY_ESTIMATOR,
                  method: str = "auto", validate=None, split: float | None = None, plot=None,
                  columns=None, gain_unit: str | None = None, phase_unit: str | None = None,
                  **deprecated) -> dict:
    """Identify a rational model of ``output`` / ``input``: modes, fit and validation.

    ``method`` 'frequency': FRF (whole periods if the input is periodic, else LPM or Welch)
    -> rational fit (:func:`fit_tf`); 'oe': output-error fit of the simulated output in the
    time domain (:func:`~fsms.identify.oe.fit_oe`, started from the frequency fit where one
    can be made); 'auto' (default): chosen by the record's properties
    (:func:`choose_method`), the choice and its reason returned in ``identification``.

    ``estimator`` 'auto' (default): whole periods when the input is periodic, else the
    local polynomial method on the whole record (resolution ``1/T``, no leakage, the
    transient removed) — Welch H1 only when the record is too short for its windows or
    ``nperseg`` asks for Welch.  'LPM' forces the LPM (periodicity is not looked for),
    'H1' / 'H2' / 'Hv' Welch (or whole periods).  ``fit_percent`` is the in-sample
    time-domain fit, named by ``fit_metric``.

    ``validate`` (another data file with the same channels and rate) or ``split`` (the
    fraction of the record fitted; the rest validates): ``validation`` holds the NRMSE fit
    on the held-out data (simulated from its estimated initial state) and the residual
    whiteness and input-residual cross-correlation tests.

    ``data`` may also be an FRF file (fsms HDF5, UFF 58 function type 4, a text table of
    ``f`` + gain/phase or re/im; decided by the content): the frequency-domain fit then uses
    the FRF as it is (with its stored error model, or a note that it has none),
    ``input``/``output`` name its channels (optional for a single output) and
    ``fit_percent`` is ``None``.

    ``poles='auto'`` chooses the order by stabilization on the FRF
    (:func:`~fsms.identify.order.select_order`; ``zeros`` then ``None`` or 'auto': as many
    zeros as poles in discrete time, one fewer in continuous time) and fits it by the
    chosen method; the choice and why are in ``order``.
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "identify_file")
    if poles == "auto" and zeros not in (None, "auto"):
        raise InputError("with --n-poles auto the zeros follow the poles (as many in discrete "
                         "time, one fewer in continuous time): leave out --n-zeros")
    if validate is not None and split is not None:
        raise InputError("give --validate or --split, not both")
    rec = read_measurement(data, fs, columns=columns, gain_unit=gain_unit,
                           phase_unit=phase_unit)
    if isinstance(rec, FRF):  # an FRF file: no estimation, no time-domain check
        if method == "oe" or validate is not None or split is not None:
            raise InputError(f"{Path(data).name} holds an FRF ({rec.method}), not a time "
                             "record: --method oe, --validate and --split need a time record")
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
        order = None
        if poles == "auto":
            order = select_order(frf, fmin_hz=fmin_hz, fmax_hz=fmax_hz, discrete=discrete,
                                 delay=delay)
            fit, poles, zeros = order.fit, order.n_poles, order.n_zeros
        else:
            fit = fit_tf(frf, poles, zeros, fmin_hz=fmin_hz, fmax_hz=fmax_hz,
                         discrete=discrete, delay=delay)
        if plot is not None:
            _save(plot_frf(frf, [fit], title=Path(data).name), plot)
        d = fit.to_dict()
        d.update({"fit_percent": None, "periodic": frf.method == "periodic",
                  "n_lines": int(fit.w.size), "warnings": list(fit.info.get("warnings", ())),
                  "estimator": frf.estimator, "frf_method": frf.method,
                  "fs": frf.fs if np.isfinite(frf.fs) else None, "input": input,
                  "output": output, "source": "frf",
                  "identification": {"method": "frequency", "chosen_by": "data",
                                     "reason": "the data file holds an FRF"}})
        return _with_order(d, poles, zeros, order)
    if input is None or output is None:
        raise InputError(f"{Path(data).name} is a time record: give --input and --output "
                         f"(its channels: {', '.join(rec.names)})")
    u, y = rec.signal(input), rec.signal(output)
    held_out = None
    if split is not None:
        split = float(split)
        n1 = int(round(split * u.size))
        if not (0 < split < 1) or min(n1, u.size - n1) < 16:
            raise InputError(f"split must be a fraction in (0, 1) leaving >= 16 samples on "
                             f"each side (got {split} of {u.size} samples)")
        held_out = (u[n1:], y[n1:], f"{Path(data).name} from sample {n1}")
        u, y = u[:n1], y[:n1]
        rec = Record(rec.fs, {input: u, output: y}, source=rec.source)
    elif validate is not None:
        vrec = read_record(validate, rec.fs if fs is None else fs, columns=columns)
        if not math.isclose(vrec.fs, rec.fs, rel_tol=1e-9):
            raise DataError(f"{Path(validate).name}: the validation record is sampled at "
                            f"{vrec.fs:g} Hz, the fitted one at {rec.fs:g} Hz")
        held_out = (vrec.signal(input), vrec.signal(output), Path(validate).name)
    order = None
    if poles == "auto":  # the order from the FRF's stabilization, whichever method fits it
        est, per = choose_estimator(u, estimator, nperseg=nperseg, periodic=periodic)
        order = select_order(frf_from_record(rec, input, [output], periodic=per,
                                             nperseg=nperseg, estimator=est),
                             fmin_hz=fmin_hz, fmax_hz=fmax_hz, discrete=discrete, delay=delay)
        poles, zeros = order.n_poles, order.n_zeros
    band = fmin_hz is not None or fmax_hz is not None
    chosen, reason = choose_method(u, rec.fs, method, band=band,
                                   frf_options=estimator != "auto" or nperseg is not None)
    if chosen == "oe":
        d, fit, frf = _identify_oe(rec, input, output, poles, zeros, discrete, periodic)
        if band or delay:
            d["warnings"].append("the output-error fit uses the whole record's band and no "
                                 "delay: --fmin/--fmax and delay are not applied with "
                                 "method 'oe'")
    else:
        d, fit, frf = _identify_frequency(rec, input, output, poles, zeros, fmin_hz, fmax_hz,
                                          discrete, periodic, nperseg, delay, estimator)
    d["identification"] = {"method": chosen, "chosen_by": "auto" if method == "auto"
                           else "user", "reason": reason}
    if held_out is not None:
        uv, yv, where = held_out
        rest = validate_model(fit, uv, yv, rec.fs, initial_state="zero")
        d["validation"] = validate_model(fit, uv, yv, rec.fs).to_dict() | {
            "data": where, "fit_percent_from_rest": rest.fit_percent,
            "metric_from_rest": rest.metric}
    if plot is not None and frf is not None:
        _save(plot_frf(frf, [fit], title=Path(data).name), plot)
    return _with_order(d, poles, zeros, order)


def _with_order(d: dict, poles: int, zeros: int, order) -> dict:
    """The fitted orders, and the automatic choice (``order``) when there was one."""
    d.update({"n_poles": int(poles), "n_zeros": int(zeros)})
    if order is not None:
        d["order"] = order.to_dict()
        if order.n_modes == 0:
            d.setdefault("warnings", []).append(f"--n-poles auto: {order.reason}")
    return d


#: records shorter than this many samples go to the output-error fit under 'auto': their
#: FRFs have too few lines per resonance for the frequency-domain fit's error model
OE_MAX_SAMPLES = 8192
#: spectral flatness (geometric / arithmetic mean of the input's PSD) below which the
#: input counts as coloured under 'auto'
OE_FLATNESS = 0.3


def choose_method(u, fs: float, method: str = "auto", *, band: bool = False,
                  frf_options: bool = False) -> tuple[str, str]:
    """``(method, reason)``: 'frequency' or 'oe' for the input ``u``, and why.

    'auto': a frequency band or FRF options asked for -> 'frequency'; a periodic input, a
    record shorter than :data:`OE_MAX_SAMPLES` samples, or a coloured input (spectral
    flatness below :data:`OE_FLATNESS`) -> 'oe' (the time-domain fit uses every sample and
    needs no FRF error model); otherwise (long broadband noise) -> 'frequency', whose
    error model gives calibrated intervals there.
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)} (got {method!r})")
    if method != "auto":
        return method, "asked for"
    if band or frf_options:
        return "frequency", "a frequency band or FRF estimator was asked for"
    if _is_periodic(u):
        return "oe", f"the input is periodic ({u.size} samples)"
    if u.size < OE_MAX_SAMPLES:
        return "oe", f"short record ({u.size} < {OE_MAX_SAMPLES} samples)"
    from scipy.signal import welch

    _, p = welch(u - np.mean(u), fs, nperseg=min(u.size, 1024))
    p = p[1: int(0.8 * p.size)]
    p = p[p > 0]
    flat = float(np.exp(np.mean(np.log(p))) / np.mean(p)) if p.size else 0.0
    if flat < OE_FLATNESS:
        return "oe", f"coloured input (spectral flatness {flat:.2f} < {OE_FLATNESS})"
    return "frequency", (f"long broadband record ({u.size} samples, spectral flatness "
                         f"{flat:.2f})")


METHODS = ("auto", "frequency", "oe")


def _identify_frequency(rec, input, output, poles, zeros, fmin_hz, fmax_hz, discrete,
                        periodic, nperseg, delay, estimator):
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
    d = fit.to_dict()
    d.update({"fit_percent": fp, "fit_metric": METRIC_STEADY if periodic else METRIC_SIM_REST,
              "periodic": bool(periodic), "n_lines": int(fit.w.size),
              "warnings": list(fit.info.get("warnings", ())),
              "estimator": frf.estimator, "frf_method": frf.method,
              "fs": rec.fs, "input": input, "output": output, "source": "record"})
    return d, fit, frf


def _identify_oe(rec, input, output, poles, zeros, discrete, periodic):
    """Output-error fit, started from the frequency-domain fit when one can be made."""
    u, y = rec.signal(input), rec.signal(output)
    if periodic is None:
        periodic = _is_periodic(u)
    start = frf = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            _, start, frf = _identify_frequency(rec, input, output, poles, zeros, None, None,
                                                discrete, periodic, None, False, "auto")
    except InputError:
        pass  # a record too short for an FRF: the time-domain starts remain
    fit = fit_oe(u, y, rec.fs, poles, zeros, discrete=discrete, start=start)
    d = fit.to_dict()
    d.update({"chi2_reduced": None,  # no known noise level in the time domain
              "fit_percent": fit.fit_percent, "fit_metric": METRIC_SIM,
              "periodic": bool(periodic), "n_samples": int(u.size),
              "oe_start": fit.info["start"], "warnings": list(fit.info.get("warnings", ())),
              "fs": rec.fs, "input": input, "output": output, "source": "record"})
    if periodic:
        d["steady_state_fit_percent"], _ = steady_state_fit(fit, u, y, rec.fs)
        d["steady_state_metric"] = METRIC_STEADY
    return d, fit, frf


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
