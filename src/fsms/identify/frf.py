"""Non-parametric frequency response functions: H1, H2, Hv with coherence and random errors.

Two estimators share one result type, :class:`FRF`:

* :func:`estimate_frf` with ``periodic=False`` -- Welch averaging of windowed, detrended,
  overlapping segments (the same segmentation and scaling as ``scipy.signal.csd``), several
  outputs in one pass sharing the input's segment FFTs;
* ``periodic=True`` (or a given ``period``) -- leakage-free DFTs over whole periods of a
  periodic or multisine excitation, averaged over periods; lines the input does not excite
  are dropped and, for a single period, the noise level is read from them.

Random errors follow Bendat & Piersol (Random Data, 4th ed., Table 9.6): for ``n_d``
independent averages the normalized random error of ``|H|`` is
``sqrt(1 - g2) / (sqrt(g2) sqrt(2 n_d))`` and the complex variance of ``H`` is
``|H|**2 (1 - g2) / (g2 n_d)``.  Overlapping segments count as ``n_eff < n_d`` averages
(Welch's formula with the window's overlap correlation).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np
from scipy import signal as _sig

from .._deprecation import renamed_band, warn_renamed
from ..errors import InputError
from .data import DataError, Record, check_fs, read_record
from .defaults import AUTO_MIN_LPM_LINES, FRF_ESTIMATOR
from .frf_error import (
    ErrorModel,
    LPMErrorModel,
    PeriodicErrorModel,
    SegmentGroups,
    WelchErrorModel,
    error_model_from_info,
)
from .frf_io import frf_file_kind, read_frf_fields, write_frf

__all__ = ["ESTIMATORS", "FRF", "canonical_estimator", "choose_estimator", "detect_period",
           "estimate_frf",
           "excited", "frf_channels", "frf_from_record", "read_frf", "read_measurement"]

ESTIMATORS = ("H1", "H2", "Hv", "LPM")
_CHUNK_BYTES = 1 << 21  # segment block processed at once (fits in L2/L3)


def _ro(a, dtype=float) -> np.ndarray:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class FRF:
    """Measured frequency response of one input to one or more outputs.

    Frequencies are stored in Hz (``f``) and offered in rad/s (``w``), as scikit-rf's
    ``Frequency`` does.  Arrays have one row per output.

    Attributes
    ----------
    f : (n_f,) array
        Frequency lines in Hz.
    H : (n_out, n_f) complex array
        Frequency response, in output units per input unit.
    coherence : (n_out, n_f) array
        Ordinary coherence ``|Gxy|**2 / (Gxx Gyy)``, 0..1 (NaN where not defined).
    variance : (n_out, n_f) array
        Estimated complex variance ``E|H_est - H|**2`` per line.
    n_averages : float
        Effective number of independent averages behind each line.
    line_correlation : tuple of float
        Correlation of the estimation errors of lines 1, 2, ... apart (window leakage);
        empty when lines are independent (whole-period DFTs).
    Gxx : (n_f,) array
        Input auto-spectral density (units**2/Hz; for periodic data units**2 per line).
    error_model : WelchErrorModel, LPMErrorModel, PeriodicErrorModel or None
        What the estimator knows about its errors (window and segment groups, LPM weights
        and noise variance, periods); ``None`` for an FRF read from another tool's file.
        The fits weight the lines and compute their intervals from it.
    """

    f: np.ndarray
    H: np.ndarray
    coherence: np.ndarray
    variance: np.ndarray
    fs: float
    n_averages: float
    estimator: str = "H1"
    input_name: str = "u"
    output_names: tuple[str, ...] = ("y",)
    input_unit: str = ""
    output_units: tuple[str, ...] = ("",)
    line_correlation: tuple[float, ...] = ()
    Gxx: np.ndarray | None = None
    method: str = "welch"
    error_model: ErrorModel | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        f = np.asarray(self.f, dtype=float)
        H = np.atleast_2d(np.asarray(self.H, dtype=complex))
        if f.ndim != 1 or H.shape[-1] != f.size:
            raise InputError(f"H has the wrong shape; expected (n_out, {f.size}) instead of "
                             f"{H.shape}")
        coh = np.broadcast_to(np.atleast_2d(np.asarray(self.coherence, dtype=float)), H.shape)
        var = np.broadcast_to(np.atleast_2d(np.asarray(self.variance, dtype=float)), H.shape)
        object.__setattr__(self, "f", _ro(f))
        object.__setattr__(self, "H", _ro(H, complex))
        object.__setattr__(self, "coherence", _ro(coh))
        object.__setattr__(self, "variance", _ro(var))
        if self.Gxx is not None:
            object.__setattr__(self, "Gxx", _ro(self.Gxx))
        names = tuple(self.output_names)
        if len(names) != H.shape[0]:
            names = tuple(f"y{i}" for i in range(H.shape[0]))
        object.__setattr__(self, "output_names", names)
        units = tuple(self.output_units)
        if len(units) != H.shape[0]:
            units = ("",) * H.shape[0]
        object.__setattr__(self, "output_units", units)
        if self.error_model is not None and not isinstance(
                self.error_model, (WelchErrorModel, LPMErrorModel, PeriodicErrorModel)):
            # an old-style info dict passed positionally: typed here
            object.__setattr__(self, "error_model", error_model_from_info(self.error_model))

    @property
    def info(self):
        """Deprecated read-only dict view of :attr:`error_model` (fsms <= 0.2's ``info``)."""
        warn_renamed("FRF.info", "FRF.error_model")
        m = self.error_model
        if m is None:
            return MappingProxyType({})
        return MappingProxyType({"lpm": m.to_info()} if isinstance(m, LPMErrorModel)
                                else m.to_info())

    # --- frequency axis, scikit-rf style
    @property
    def w(self) -> np.ndarray:
        """Frequency lines in rad/s."""
        return 2 * np.pi * self.f

    @property
    def n_outputs(self) -> int:
        return self.H.shape[0]

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of the complex estimate, ``sqrt(variance)``."""
        return np.sqrt(self.variance)

    @property
    def magnitude_error(self) -> np.ndarray:
        """Normalized random error of ``|H|`` (Bendat & Piersol eq. 9.90)."""
        g2 = np.clip(self.coherence, 1e-12, 1.0)
        return np.sqrt((1 - g2) / (2 * g2 * self.n_averages))

    @property
    def phase_error(self) -> np.ndarray:
        """Standard deviation of the phase in rad (equal to the magnitude error)."""
        return self.magnitude_error

    @property
    def coherence_error(self) -> np.ndarray:
        """Normalized random error of the coherence estimate (B & P eq. 9.82)."""
        g2 = np.clip(self.coherence, 1e-12, 1.0)
        return np.sqrt(2) * (1 - g2) / (np.sqrt(g2) * np.sqrt(self.n_averages))

    def output_index(self, output: int | str) -> int:
        if isinstance(output, str):
            if output not in self.output_names:
                raise InputError(f"output '{output}' not in this FRF; available: "
                                 f"{', '.join(self.output_names)}")
            return self.output_names.index(output)
        if not -self.n_outputs <= int(output) < self.n_outputs:
            raise InputError(f"output index {output} out of range for {self.n_outputs} outputs")
        return int(output) % self.n_outputs

    def select(self, fmin_hz: float | None = None, fmax_hz: float | None = None, *,
               outputs: Sequence[int | str] | None = None, **deprecated) -> FRF:
        """The lines with ``fmin_hz <= f <= fmax_hz`` (Hz) and/or a subset of the outputs."""
        fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "FRF.select")
        keep = np.ones(self.f.size, bool)
        if fmin_hz is not None:
            keep &= self.f >= fmin_hz
        if fmax_hz is not None:
            keep &= self.f <= fmax_hz
        if fmin_hz is not None and fmax_hz is not None and fmin_hz >= fmax_hz:
            raise InputError(f"fmin_hz must be below fmax_hz (got {fmin_hz} >= {fmax_hz} Hz)")
        if not keep.any():
            raise InputError(f"no frequency lines between {fmin_hz} and {fmax_hz} Hz (data cover "
                             f"{self.f[0]:.6g} to {self.f[-1]:.6g} Hz)")
        rows = (list(range(self.n_outputs)) if outputs is None
                else [self.output_index(o) for o in outputs])
        model = self.error_model
        if model is not None and rows != list(range(self.n_outputs)):
            model = model.rows(rows)
        return replace(self, f=self.f[keep], H=self.H[np.ix_(rows, keep)], error_model=model,
                       coherence=self.coherence[np.ix_(rows, keep)],
                       variance=self.variance[np.ix_(rows, keep)],
                       Gxx=None if self.Gxx is None else self.Gxx[keep],
                       output_names=tuple(self.output_names[r] for r in rows),
                       output_units=tuple(self.output_units[r] for r in rows))

    def to_frd(self, output: int | str = 0):
        """python-control ``FrequencyResponseData`` of one output (omega in rad/s)."""
        import control

        i = self.output_index(output)
        return control.frd(self.H[i], self.w, name=f"{self.output_names[i]}/{self.input_name}")

    def to_dict(self) -> dict:
        """JSON-ready summary (Hz; magnitudes and phases per output)."""
        return {"f_hz": self.f.tolist(), "estimator": self.estimator, "method": self.method,
                "fs": self.fs, "n_averages": self.n_averages, "input": self.input_name,
                "outputs": [{"name": n, "unit": u, "re": self.H[i].real.tolist(),
                             "im": self.H[i].imag.tolist(),
                             "coherence": _nan_to_none(self.coherence[i]),
                             "std": _nan_to_none(self.std[i])}
                            for i, (n, u) in enumerate(zip(self.output_names,
                                                           self.output_units))]}

    def save(self, path) -> None:
        """Write as UFF 58 (``.uff``/``.unv``: FRF + coherence) or HDF5 (``.h5``)."""
        write_frf(self, path)


def _nan_to_none(a: np.ndarray) -> list:
    return [None if not math.isfinite(v) else float(v) for v in a]


# ---------------------------------------------------------------- helpers


def _window(window, nperseg: int) -> np.ndarray:
    if isinstance(window, np.ndarray) or isinstance(window, (list, tuple)) and \
            not isinstance(window, tuple):
        w = np.asarray(window, dtype=float)
        if w.shape != (nperseg,):
            raise InputError(f"window has the wrong length; expected {nperseg} instead of "
                             f"{w.size}")
        return w
    try:
        return _sig.get_window(window, nperseg)
    except (ValueError, TypeError) as exc:
        raise InputError(f"window: {exc}") from None


def _effective_averages(w: np.ndarray, step: int, n_seg: int) -> float:
    """Welch's equivalent number of independent averages for overlapping segments."""
    s2 = np.sum(w * w)
    total = 0.0
    for j in range(1, n_seg):
        lag = j * step
        if lag >= w.size:
            break
        rho = np.sum(w[:-lag] * w[lag:]) / s2
        total += (1 - j / n_seg) * rho**2
    return n_seg / (1 + 2 * total)


def _line_correlation(w: np.ndarray, lags: int = 3) -> tuple[float, ...]:
    """Correlation of H1 errors between lines j apart: |sum w^2 e^{-2pi i jn/N}|^2 / (sum w^2)^2.

    The error of H1 at a line is (noise DFT x conj(input DFT)) / Gxx; for white input and
    noise seen through the same window both factors have correlation r_j, so the product
    has |r_j|^2.
    """
    n = w.size
    w2 = w * w
    out = []
    for j in range(1, lags + 1):
        r = np.sum(w2 * np.exp(-2j * np.pi * j * np.arange(n) / n)) / np.sum(w2)
        out.append(float(abs(r) ** 2))
    while out and out[-1] < 1e-6:
        out.pop()
    return tuple(out)


def _check_finite(u: np.ndarray, Y: np.ndarray) -> None:
    for name, arr in (("input", u), ("output", Y)):
        # a sum is NaN/inf when any sample is (or on overflow): one cheap pass, then count
        if not np.isfinite(np.sum(arr)) and not np.isfinite(arr).all():
            raise InputError(f"{name} has {int((~np.isfinite(arr)).sum())} NaN/inf samples")


def _as_signals(u, ys, check_finite: bool = True) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    if u.ndim != 1:
        raise InputError(f"the input must be 1-D; got shape {u.shape}")
    Y = np.atleast_2d(np.asarray(ys, dtype=float))
    if Y.shape[-1] != u.size:
        if Y.shape[0] == u.size:
            Y = Y.T
        else:
            raise InputError(f"outputs have {Y.shape[-1]} samples, the input has {u.size}")
    if check_finite:
        _check_finite(u, Y)
    if u.min() == u.max():
        raise InputError("the input channel is constant: it excites nothing, no FRF can be "
                         "estimated")
    return u, Y


def _rfft(b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Real FFT along the last axis: numpy's (pocketfft C++, SIMD) is the faster one here."""
    return np.fft.rfft(b, axis=-1, out=out)


def _spectra(u: np.ndarray, Y: np.ndarray, w: np.ndarray, noverlap: int, detrend: str | bool,
             fs: float, n_groups: int = 8):
    """Welch auto/cross spectra, one pass over the input and each output (csd scaling).

    Segments are split into ``n_groups`` contiguous groups whose (unnormalized) sums are
    returned too (for the delete-a-group jackknife); groups run on two threads (numpy's FFT
    and ufuncs release the GIL), each over cache-sized blocks of segments.
    """
    nperseg = w.size
    step = nperseg - noverlap
    n_seg = (u.size - noverlap) // step
    n_f = nperseg // 2 + 1
    chunk = max(1, _CHUNK_BYTES // (8 * nperseg))
    scale = np.full(n_f, 2.0 / (fs * np.sum(w * w)))
    scale[0] /= 2
    if nperseg % 2 == 0:
        scale[-1] /= 2
    n_out = Y.shape[0]

    def seg_fft(x: np.ndarray, i0: int, m: int, buf: np.ndarray,
                out: np.ndarray) -> np.ndarray:
        view = np.lib.stride_tricks.as_strided(
            x[i0 * step:], shape=(m, nperseg), strides=(step * x.strides[0], x.strides[0]),
            writeable=False)
        b = buf[:m]
        if detrend == "constant":
            np.subtract(view, view.mean(axis=1, keepdims=True), out=b)
        elif detrend == "linear":
            b[:] = _sig.detrend(view, axis=1, type="linear")
        else:
            b[:] = view
        b *= w
        return _rfft(b, out[:m])

    def power(F: np.ndarray) -> np.ndarray:
        a = np.einsum("sf,sf->f", F.view(np.float64), F.view(np.float64))
        return a[0::2] + a[1::2]

    n_groups = min(n_groups, n_seg)
    bounds = [g * n_seg // n_groups for g in range(n_groups + 1)]
    gxx = np.zeros((n_groups, n_f))
    gyy = np.zeros((n_groups, n_out, n_f))
    gxy = np.zeros((n_groups, n_out, n_f), complex)

    def do_groups(gs) -> None:
        # a non-finite sample (inf - inf) is reported by the caller, not warned about here
        with np.errstate(invalid="ignore", over="ignore"):
            _do_groups(gs)

    def _do_groups(gs) -> None:
        buf = np.empty((chunk, nperseg))
        fu, fy = (np.empty((chunk, n_f), complex) for _ in range(2))  # FFT outputs, reused
        for g in gs:
            for i0 in range(bounds[g], bounds[g + 1], chunk):
                m = min(chunk, bounds[g + 1] - i0)
                U = seg_fft(u, i0, m, buf, fu)
                gxx[g] += power(U)
                for k in range(n_out):
                    Yk = seg_fft(Y[k], i0, m, buf, fy)
                    gyy[g, k] += power(Yk)
                    gxy[g, k] += np.vecdot(U, Yk, axis=0)  # sum_s conj(U) Y, no conj copy

    n_threads = 2 if n_seg * nperseg * (n_out + 1) > (1 << 22) and n_groups >= 2 else 1
    if n_threads == 1:
        do_groups(range(n_groups))
    else:
        from concurrent.futures import ThreadPoolExecutor

        # the calling thread takes half the groups itself: its core is the one already
        # running (after single-threaded work the other core starts cold; two fresh workers
        # and a waiting caller measured 13 % slower, docs/decisions.md ID9)
        with ThreadPoolExecutor(1) as ex:
            other = ex.submit(do_groups, range(1, n_groups, 2))
            do_groups(range(0, n_groups, 2))
            other.result()
    with np.errstate(invalid="ignore", over="ignore"):
        Gxx, Gyy, Gxy = gxx.sum(0), gyy.sum(0), gxy.sum(0)
        groups = {"counts": np.diff(bounds), "Gxx": gxx * scale, "Gyy": gyy * scale,
                  "Gxy": gxy * scale}
        Gxx *= scale / n_seg
        Gyy *= scale / n_seg
        Gxy *= scale / n_seg
    return Gxx, Gyy, Gxy, n_seg, groups


def spectra_estimate(Gxx, Gyy, Gxy, estimator: str):
    """``(H, coherence)`` of the estimator ``estimator`` (H1, H2, Hv) from auto and cross
    spectra (the fits and the grey-box jackknife re-estimate from spectra this way)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        coh = np.abs(Gxy) ** 2 / (Gxx * Gyy)
        if estimator == "H1":
            H = Gxy / Gxx
        elif estimator == "H2":
            H = Gyy / np.conj(Gxy)
        else:  # Hv: total least squares with equal input/output noise (Shin & Hammond 9.76)
            d = Gyy - Gxx
            H = (d + np.sqrt(d**2 + 4 * np.abs(Gxy) ** 2)) / (2 * np.conj(Gxy))
    return H, np.clip(coh, 0.0, 1.0)


# ---------------------------------------------------------------- period detection


def detect_period(u, *, min_period: int = 8, rtol: float = 0.05) -> tuple[int, int]:
    """Detect a periodic excitation; returns ``(period_samples, n_periods)``.

    First looks for the largest number ``P >= 2`` of equal whole periods that repeat within
    ``rtol`` (relative RMS of the period-to-period difference).  Failing that, the record is
    one whole period if the input's spectrum has unexcited lines inside its band (at least
    a quarter of the in-band lines below 1e-2 of the upper quartile of the 17 nearest
    lines): a leakage-free multisine or periodic sweep.  Random (non-periodic) input,
    white or coloured, fills every line; then a ``ValueError`` says so.
    """
    u = np.asarray(u, dtype=float)
    n = u.size
    x = u - u.mean()
    norm = np.linalg.norm(x)
    if norm == 0:
        raise InputError("the input channel is constant: it excites nothing")
    for p in range(n // min_period, 1, -1):
        if n % p:
            continue
        L = n // p
        blocks = x.reshape(p, L)
        if np.linalg.norm(blocks - blocks.mean(axis=0)) <= rtol * norm:
            return L, p
    power = np.abs(np.fft.rfft(x)[1:]) ** 2
    top = np.sort(power)[::-1]
    strong = top[: max(1, top.size // 10)]
    band = np.nonzero(power > 1e-3 * strong.min())[0]
    lo, hi = band.min(), band.max()
    inband = power[lo:hi + 1]
    if inband.size >= 8:
        # unexcited = far below the local level (upper quartile of the 17 nearest lines): a
        # random input's periodogram is exponential about a smooth spectrum (1.4 % of its
        # lines fall below 1e-2 of the local upper quartile, whatever the colour of the
        # spectrum); a multisine's skipped lines sit orders of magnitude below their
        # neighbours
        from scipy.ndimage import percentile_filter

        local = percentile_filter(inband, 75, size=17, mode="nearest")
        if np.mean(inband < 1e-2 * local) >= 0.25:
            return n, 1
    raise InputError("no periodicity found in the input: it is neither repeated whole "
                     "periods nor a leakage-free multisine (give --period, or use Welch)")


def canonical_estimator(name, allowed: Sequence[str] = ESTIMATORS) -> str:
    """The estimator's name as spelt in ``allowed`` ('lpm' -> 'LPM', 'hv' -> 'Hv')."""
    for e in allowed:
        if str(name).lower() == e.lower():
            return e
    raise InputError(f"estimator must be one of {', '.join(allowed)} (got {name!r})")


def excited(power: np.ndarray, rel: float) -> np.ndarray:
    """Lines whose input power is at least ``rel`` x the excited band's level (its 90th
    percentile): a random input's band, robust to a few strong lines."""
    power = np.asarray(power, float)
    return power >= rel * np.percentile(power, 90)


def _excited_lines(U: np.ndarray, rel: float) -> np.ndarray:
    p = np.abs(U) ** 2
    p[0] = 0.0
    return np.nonzero(p > rel * p.max())[0]


def _periodic(u: np.ndarray, Y: np.ndarray, fs: float, period: int | None, estimator: str,
              line_threshold: float):
    n = u.size
    if period is None:
        period, n_per = detect_period(u)
    else:
        period = int(period)
        if period < 4 or period > n:
            raise InputError(f"period must be between 4 and {n} samples (got {period})")
        n_per = n // period
    x = u[: n_per * period].reshape(n_per, period)
    Ys = Y[:, : n_per * period].reshape(Y.shape[0], n_per, period)
    Uk = np.fft.rfft(x, axis=-1)
    Yk = np.fft.rfft(Ys, axis=-1)
    Um, Ym = Uk.mean(axis=0), Yk.mean(axis=1)
    lines = _excited_lines(Um, line_threshold)
    if lines.size < 2:
        raise InputError("the input excites fewer than 2 frequency lines")
    f_all = np.fft.rfftfreq(period, 1 / fs)
    H = Ym[:, lines] / Um[lines]
    if n_per >= 2:
        # sample variance over periods of the output and input line values (noise)
        var_y = np.var(Yk[:, :, lines], axis=1, ddof=1)
        var_u = np.var(Uk[:, lines], axis=0, ddof=1)
        Gxx = np.mean(np.abs(Uk[:, lines]) ** 2, axis=0)
        Gyy = np.mean(np.abs(Yk[:, :, lines]) ** 2, axis=1)
        Gxy = np.mean(np.conj(Uk[:, lines]) * Yk[:, :, lines], axis=1)
        if estimator != "H1":
            H = spectra_estimate(Gxx, Gyy, Gxy, estimator)[0]
        _, coh = spectra_estimate(Gxx, Gyy, Gxy, "H1")
        variance = (var_y + np.abs(H) ** 2 * var_u) / (n_per * np.abs(Um[lines]) ** 2)
        navg = float(n_per)
        noise_from = "periods"
    else:
        # one period: the output's unexcited lines carry the noise (odd-multisine analysis)
        others = np.setdiff1d(np.arange(1, f_all.size), lines)
        if others.size < 2:
            raise InputError("a single period with every line excited: no noise estimate "
                             "possible (record more periods)")
        variance = np.empty(H.shape)
        for k in range(Y.shape[0]):
            pn = np.abs(Ym[k, others]) ** 2
            # local noise level: median of the 8 nearest unexcited lines (robust to spikes)
            idx = np.searchsorted(others, lines)
            for j, i in enumerate(idx):
                nb = pn[max(0, i - 4): i + 4]
                variance[k, j] = np.median(nb) / math.log(2)  # median of exp. dist -> mean
        variance /= np.abs(Um[lines]) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            coh = np.clip(1 / (1 + variance / np.abs(H) ** 2), 0, 1)
        navg = 1.0
        noise_from = "unexcited lines"
    model = PeriodicErrorModel(int(period), int(n_per), noise_from, tuple(lines.tolist()))
    return f_all[lines], H, coh, variance, navg, np.abs(Um[lines]) ** 2, model


# ---------------------------------------------------------------- local polynomial method

_LPM_CHUNK = 4096  # lines solved at once
LPM_NOISE_FLOOR = 1e-8  # least noise power per line, relative to the output's (-80 dB)


def _lpm(u: np.ndarray, Y: np.ndarray, fs: float, order: int, half_width: int | None,
         fmin_hz: float | None, fmax_hz: float | None, noise_smooth: int,
         line_threshold: float = 1e-4):
    """Local polynomial method (Pintelon & Schoukens, System Identification, 2nd ed., 7.2).

    At each DFT line ``k`` of the whole record the ``2n + 1`` neighbouring lines ``k + r``
    are fitted by least squares with ``Y(k+r) = G(k+r) U(k+r) + T(k+r) + V(k+r)``, ``G`` and
    the transient (leakage) term ``T`` polynomials of degree ``R`` in ``r``.  ``G(k)`` is the
    FRF; the residuals give the noise variance at the line with ``q = 2n + 1 - 2(R + 1)``
    degrees of freedom; ``G(k) = w_k . Y(window)`` is linear in the data, so its variance
    (and its covariance with neighbouring lines) follows from ``w_k`` and the noise
    variance.
    """
    R = int(order)
    if R < 0:
        raise InputError(f"lpm_order must be >= 0 (got {order})")
    p = 2 * (R + 1)
    n = R + 2 if half_width is None else int(half_width)  # default: q = 3 dof per line
    m = 2 * n + 1
    q = m - p
    if q < 1:
        raise InputError(f"lpm_half_width must be at least {R + 1} for order {R} (got {n}): "
                         f"2n + 1 lines must exceed the {p} local parameters")
    N = u.size
    U = np.fft.rfft(u - u.mean())
    Yf = np.fft.rfft(Y - Y.mean(axis=1, keepdims=True), axis=-1)
    n_line = U.size - 1  # usable lines 1 .. n_line (no DC)
    if n_line < m:
        raise InputError(f"the record has {N} samples: too short for a local window of "
                         f"{m} lines (lpm_half_width={n})")
    df = fs / N
    k_all = np.arange(1, n_line + 1)
    sel = np.ones(k_all.size, bool)
    if fmin_hz is not None:
        sel &= k_all * df >= fmin_hz
    if fmax_hz is not None:
        sel &= k_all * df <= fmax_hz
    k_lines = k_all[sel]
    if k_lines.size == 0:
        raise InputError(f"no frequency lines between {fmin_hz} and {fmax_hz} Hz")
    start = np.clip(k_lines - n, 1, n_line - m + 1)  # windows stay inside 1 .. n_line
    n_out = Y.shape[0]
    L = k_lines.size
    G = np.full((n_out, L), np.nan + 0j)
    s2 = np.full((n_out, L), np.nan)
    wts = np.zeros((L, m), complex)
    suu = np.zeros(L)
    ok = np.zeros(L, bool)
    idx_m = np.arange(m)
    for c0 in range(0, L, _LPM_CHUNK):
        sl = slice(c0, min(L, c0 + _LPM_CHUNK))
        j = start[sl, None] + idx_m  # (l, m) DFT lines of each window
        r = (j - k_lines[sl, None]) / n  # scaled offsets
        Uw = U[j]
        pw = np.mean(np.abs(Uw) ** 2, axis=1)
        su = np.sqrt(np.where(pw > 0, pw, 1.0))
        powers = r[:, :, None] ** np.arange(R + 1)  # (l, m, R+1)
        K = np.concatenate([(Uw / su[:, None])[:, :, None] * powers, powers], axis=2)
        # column-normalized batched pseudo-inverse; rank-deficient windows are dropped
        uu, sv, vh = np.linalg.svd(K, full_matrices=False)
        good = sv[:, -1] > 1e-9 * sv[:, 0]
        inv = np.where(sv > 1e-12 * sv[:, :1], 1 / np.where(sv > 0, sv, 1), 0.0)
        P = np.einsum("lji,lj,lmj->lim", vh.conj(), inv, uu.conj())  # (l, p, m)
        w = P[:, 0, :] / su[:, None]
        Yw = Yf[:, j]  # (n_out, l, m)
        th = np.einsum("lpm,olm->olp", P, Yw)
        E = Yw - np.einsum("lmp,olp->olm", K, th)
        G[:, sl] = th[:, :, 0] / su
        s2[:, sl] = np.sum(np.abs(E) ** 2, axis=2) / q
        wts[sl] = w
        suu[sl] = pw
        ok[sl] = good
    # lines the input does not excite (local input power below line_threshold x the level of
    # the excited band, its 90th percentile) carry no FRF: the local polynomials would only
    # fit the output noise there, with a huge |G| and a spuriously high coherence
    if ok.any():
        ok[ok] = excited(suu[ok], line_threshold)
    if not ok.any():
        raise InputError("the input excites no frequency line in range: no FRF can be "
                         "estimated")
    # noise variance smoothed over neighbouring lines (running median, scaled to the mean
    # of the Gamma(q)/q law of a q-dof estimate): weights and intervals must not follow each
    # line's own residual
    from scipy.ndimage import median_filter, uniform_filter1d
    from scipy.stats import gamma

    corr = q / gamma.median(q)
    s2s = np.empty_like(s2)
    n_inflated = 0
    for o in range(n_out):
        v = np.where(ok, s2[o], np.nan)
        fill = np.nanmedian(v)
        v = np.where(np.isfinite(v), v, fill)
        wide = median_filter(v, size=max(1, int(noise_smooth)) | 1, mode="nearest") * corr
        # where the local residuals (mean over one window) far exceed the smooth noise level,
        # the polynomials do not follow G or the transient (a resonance narrower than a few
        # lines): keep the local level, so that such lines weigh and count what they are worth
        local = uniform_filter1d(v, size=m, mode="nearest")
        big = local > 4 * wide
        n_inflated = max(n_inflated, int(big.sum()))
        # floor at -80 dB of the output's mean line power: on (near) noise-free data the
        # residuals are the polynomials' own approximation error, tiny away from the
        # resonances and large at them, and weights from that would discard the resonances
        # (the tutorial's noise-free gauge: 2.29 Hz for a 1.98 Hz mode; 1.9818 with this)
        floor = LPM_NOISE_FLOOR * np.mean(np.abs(Yf[o, k_lines[ok]]) ** 2)
        s2s[o] = np.maximum(np.where(big, local, wide), floor)
    gain = np.sum(np.abs(wts) ** 2, axis=1)  # ||w_k||^2: var(G_k) = sigma_V^2 ||w_k||^2
    var = s2s * gain
    G[:, ~ok] = np.nan
    var[:, ~ok] = np.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        sig_pow = np.abs(G) ** 2 * suu
        coh = np.clip(sig_pow / (sig_pow + s2s), 0.0, 1.0)
        n_eff = float(np.nanmedian(1 / (suu[ok] * gain[ok])))
    f = k_lines * df
    model = LPMErrorModel(
        order=R, half_width=n, dof=q, df=df, n_samples=N, f=f, k=k_lines.astype(int),
        start=start.astype(int), weights=wts.astype(complex),
        # E[G_k] = sum_r kernel[k, r] G(line start_k + r) for a model G: what the fit
        # compares the estimate with (the LPM's own smoothing of G)
        kernel=(wts * U[start[:, None] + idx_m]).astype(complex), noise_var=s2s,
        noise_var_raw=s2, valid=ok.astype(bool), lines_inflated=n_inflated)
    Gxx = suu * 2 / (fs * N)
    return f, G, coh, var, n_eff, Gxx, model


# ---------------------------------------------------------------- public estimator


def estimate_frf(u, y, fs: float, *, estimator: str = FRF_ESTIMATOR, window="hann",
                 nperseg: int | None = None, noverlap: int | None = None,
                 detrend: str | bool = "constant", periodic: bool = False,
                 period: int | None = None, fmin_hz: float | None = None,
                 fmax_hz: float | None = None, line_threshold: float = 1e-4,
                 lpm_order: int = 4, lpm_half_width: int | None = None,
                 lpm_smooth: int = 201,
                 input_name: str = "u", output_names: Sequence[str] | None = None,
                 input_unit: str = "", output_units: Sequence[str] | None = None,
                 **deprecated) -> FRF:
    """Estimate the FRF from input ``u`` to one or more outputs ``y``.

    Parameters
    ----------
    u : (n,) array
        Input (excitation) samples.
    y : (n,) or (n_out, n) array
        Output samples; several outputs share the input's spectra (one pass).
    fs : float
        Sampling rate in Hz.
    estimator : {'H1', 'H2', 'Hv', 'LPM', 'auto'}
        'auto': as ``fsms identify`` chooses (:func:`choose_estimator`; periodicity looked
        for unless ``periodic`` or ``period`` is given).  H1 = Gxy/Gxx
        (noise on the output), H2 = Gyy/Gyx (noise on the input), Hv (total
        least squares, equal noise on both); 'LPM' the local polynomial method on the DFT
        of the whole record (no window, resolution ``fs / n``; transient/leakage removed;
        noise variance per line from the local residuals; noise on the output).
    window, nperseg, noverlap, detrend
        Welch options as in ``scipy.signal.csd``; default ``nperseg = min(n, 1024)`` and
        half overlap.  Ignored with ``periodic``.
    periodic : bool
        DFTs over whole periods (detected, or ``period`` samples), averaged over periods;
        leakage-free for periodic / multisine excitation.  Only excited lines are kept
        (input power above ``line_threshold`` x the strongest line).
    line_threshold : float
        Excited-line test: periodic, relative to the strongest line; 'LPM', the local
        input power relative to the excited band's level (its 90th percentile) — lines below
        it are left out (NaN).
    fmin_hz, fmax_hz : float, optional
        Keep lines in this range (Hz).
    lpm_order, lpm_half_width, lpm_smooth
        LPM only: degree ``R`` of the local polynomials of G and of the transient, half
        width ``n`` of the local window of ``2n + 1`` lines (default ``R + 2``: 3 degrees
        of freedom per line for the noise), and the running-median length (lines) that
        smooths the per-line noise variance.

    Returns
    -------
    FRF
        ``H`` in output units per input unit; ``Gxx`` in input units**2/Hz (Welch).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(8192)
    >>> y = np.convolve(u, [0.5, 0.5])[:8192]
    >>> frf = estimate_frf(u, y, fs=100.0, nperseg=256)
    >>> bool(np.allclose(abs(frf.H[0, 0]), 1.0, rtol=1e-2))
    True
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "estimate_frf")
    fs = check_fs(fs)
    if str(estimator).lower() == "auto":
        estimator, periodic = choose_estimator(u, "auto", nperseg=nperseg, periodic=(
            periodic or None) if period is None else True)
    estimator = canonical_estimator(estimator)
    welch = estimator != "LPM" and not periodic and period is None
    # Welch: a NaN/inf sample shows in the spectra of its segments, checked there (saves a
    # pass over the data, ~7 % of the estimate)
    u, Y = _as_signals(u, y, check_finite=not welch)
    n_out = Y.shape[0]
    names = tuple(output_names) if output_names is not None else tuple(
        f"y{i}" for i in range(n_out)) if n_out > 1 else ("y",)
    if len(names) != n_out:
        raise InputError(f"output_names has {len(names)} names for {n_out} outputs")
    units = tuple(output_units) if output_units is not None else ("",) * n_out
    if estimator == "LPM":
        if periodic or period is not None:
            raise InputError("estimator 'LPM' is for non-periodic records; periodic data "
                             "use whole-period DFTs (periodic=True with H1/H2/Hv)")
        f, H, coh, var, navg, Gxx, info = _lpm(u, Y, fs, lpm_order, lpm_half_width, fmin_hz,
                                               fmax_hz, lpm_smooth, line_threshold)
        return FRF(f, H, coh, var, fs, navg, "LPM", input_name, names, input_unit, units,
                   (), Gxx, "lpm", info)
    if periodic or period is not None:
        f, H, coh, var, navg, Gxx, info = _periodic(u, Y, fs, period, estimator,
                                                   line_threshold)
        frf = FRF(f, H, coh, var, fs, navg, estimator, input_name, names, input_unit, units,
                  (), Gxx, "periodic", info)
    else:
        if nperseg is None:
            nperseg = min(u.size, 1024)
        nperseg = int(nperseg)
        if nperseg < 4:
            raise InputError(f"nperseg must be at least 4 (got {nperseg})")
        if u.size < nperseg:
            raise InputError(f"the record has {u.size} samples, fewer than one segment "
                             f"(nperseg={nperseg})")
        noverlap = nperseg // 2 if noverlap is None else int(noverlap)
        if not 0 <= noverlap < nperseg:
            raise InputError(f"noverlap must be in [0, nperseg) (got {noverlap})")
        if detrend not in ("constant", "linear", False, None, "none"):
            raise InputError(f"detrend must be 'constant', 'linear' or False (got {detrend!r})")
        w = _window(window, nperseg)
        Gxx, Gyy, Gxy, n_seg, groups = _spectra(u, Y, w, noverlap,
                                        detrend if detrend not in (None, "none") else False,
                                        fs)
        used = (n_seg - 1) * (nperseg - noverlap) + nperseg  # the samples after: in no segment
        if not (np.isfinite(Gxx).all() and np.isfinite(Gyy).all()
                and np.isfinite(u[used:]).all() and np.isfinite(Y[:, used:]).all()):
            _check_finite(u, Y)
            raise InputError("the spectra overflow (samples near the float range): scale "
                             "the data")
        if np.all(Gxx[1:] <= 1e-300):
            raise InputError("the input channel has no power: it excites nothing")
        H, coh = spectra_estimate(Gxx, Gyy, Gxy, estimator)
        navg = _effective_averages(w, nperseg - noverlap, n_seg)
        with np.errstate(divide="ignore", invalid="ignore"):
            var = np.abs(H) ** 2 * (1 - coh) / (coh * navg)
        f = np.fft.rfftfreq(nperseg, 1 / fs)
        model = WelchErrorModel(nperseg, noverlap, n_seg, w, Gyy, Gxy, SegmentGroups(
            groups["counts"], groups["Gxx"], groups["Gyy"], groups["Gxy"], f, estimator))
        frf = FRF(f, H, coh, var, fs, navg, estimator, input_name, names, input_unit, units,
                  _line_correlation(w), Gxx, "welch", model)
    if fmin_hz is not None or fmax_hz is not None:
        frf = frf.select(fmin_hz, fmax_hz)
    return frf


def choose_estimator(u, estimator: str = "auto", *, nperseg: int | None = None,
                     periodic: bool | None = None) -> tuple[str, bool]:
    """``(estimator, periodic)`` that ``estimator='auto'`` means for input ``u`` (the rule of
    ``fsms identify``): whole periods when the input is periodic (``periodic=None``: looked
    for), else the LPM on the whole record -- Welch H1 only when ``nperseg`` asks for it or
    the record has fewer than :data:`~fsms.identify.defaults.AUTO_MIN_LPM_LINES` lines.
    Another estimator is returned as it is (canonical spelling)."""
    estimator = canonical_estimator(estimator, ("auto",) + ESTIMATORS)
    u = np.asarray(u, dtype=float)
    if periodic is None:
        periodic = estimator != "LPM" and _is_periodic(u)
    if estimator == "auto":
        estimator = ("H1" if periodic or nperseg is not None
                     or u.size // 2 < AUTO_MIN_LPM_LINES else "LPM")
    return estimator, bool(periodic)


def _is_periodic(u) -> bool:
    try:
        detect_period(u)
    except ValueError:
        return False
    return True


def frf_from_record(record: Record, input: str, outputs: Sequence[str] | str, **kw) -> FRF:
    """:func:`estimate_frf` on named, calibrated channels of a :class:`Record`.

    ``estimator='auto'`` chooses as ``fsms identify`` does (:func:`choose_estimator`:
    whole periods, LPM or Welch); the default is :data:`~fsms.identify.defaults.
    FRF_ESTIMATOR`, ``fsms frf``'s.
    """
    if isinstance(outputs, str):
        outputs = [outputs]
    if not outputs:
        raise DataError("give at least one output channel")
    u = record.signal(input)
    Y = np.vstack([record.signal(o) for o in outputs])
    if np.ptp(u) == 0:
        raise DataError(f"input channel '{input}' is constant: it excites nothing")
    flat = [o for o, y in zip(outputs, Y) if np.ptp(y) == 0]
    if flat:  # a fit to it would report a confident model of nothing
        raise DataError(f"output channel '{flat[0]}' is constant: the record has no response "
                        "to identify")
    return estimate_frf(u, Y, record.fs, input_name=input, output_names=list(outputs),
                        input_unit=record.units[input],
                        output_units=[record.units[o] for o in outputs], **kw)


def frf_channels(frf: FRF, input: str | None, outputs: Sequence[str] | None,
                 where: str = "") -> FRF:
    """The FRF of the named outputs (all when ``None``), its input checked or named.

    ``input``/``outputs`` name an FRF file's channels as ``--input/--output`` name a
    record's; an FRF of another tool's file that does not name its input (``u``) takes the
    given name.
    """
    where = f"{where}: " if where else ""
    outputs = list(frf.output_names) if outputs is None else list(outputs)
    missing = [o for o in outputs if o not in frf.output_names]
    if missing:
        raise InputError(f"{where}output '{missing[0]}' not in this FRF; its outputs: "
                         f"{', '.join(frf.output_names)}")
    named = not (frf.method in ("uff", "table") and frf.input_name == "u")
    if input is not None and input != frf.input_name and named:
        raise InputError(f"{where}the FRF's input is '{frf.input_name}', not '{input}'")
    if outputs != list(frf.output_names):
        frf = frf.select(outputs=outputs)
    return frf if input is None else replace(frf, input_name=input)


# ------------------------------------------------------------------ FRF files


def read_frf(path: str | Path, *, fs: float | None = None, gain_unit: str | None = None,
             phase_unit: str | None = None, columns=None) -> FRF:
    """Read an FRF file: fsms HDF5 (with its error model), UFF 58 function type 4 (written
    by any tool; coherence from type 6), or a text table of ``f`` and gain/phase or re/im
    (see :mod:`fsms.identify.frf_io`).  ``fs`` (Hz) gives the sampling rate of the
    measurement where the file does not store it (UFF and text files of other tools; needed
    by discrete-time and ZOH fits)."""
    fields = read_frf_fields(path, gain_unit=gain_unit, phase_unit=phase_unit,
                             columns=columns)
    if fs is not None:
        fields["fs"] = check_fs(fs)
    return FRF(**fields)


def read_measurement(path: str | Path, fs: float | None = None, *, columns=None,
                     gain_unit: str | None = None, phase_unit: str | None = None
                     ) -> Record | FRF:
    """A data file's content: an :class:`FRF` for an FRF file (decided by the content,
    :func:`fsms.identify.frf_io.frf_file_kind`), else a :class:`Record`."""
    if frf_file_kind(path, columns) == "frf":
        return read_frf(path, fs=fs, gain_unit=gain_unit, phase_unit=phase_unit,
                        columns=columns)
    return read_record(path, fs, columns=columns)
