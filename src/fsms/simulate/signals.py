"""Input signals: joint torques, prescribed joint motion, macro-manipulator motion.

A :class:`Signal` is a scalar function of time with its first two derivatives, made of
terms that compiled code evaluates directly (see :mod:`fsms.simulate._signals`): constants,
sampled tables (zero-order hold, linear, cubic spline), smooth rest-to-rest profiles, sine
sweeps, and band-limited random signals.  Signals add and scale::

    u = 0.2 * sweep(1.0, 0.5, 20.0, duration=10.0) + constant(0.05)

Times are in s, frequencies of sweeps and random bands in Hz (``*_hz``), amplitudes in the
unit of the channel the signal drives (N m for a torque, rad for a joint angle, m for the
radial position).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from . import _signals as ks

__all__ = ["Signal", "constant", "random_signal", "rest_to_rest", "sweep", "table"]

_KIND_NAMES = {ks.CONST: "constant", ks.ZOH: "table-zoh", ks.LINEAR: "table-linear",
               ks.PPOLY: "table-cubic", ks.PROFILE: "rest-to-rest", ks.CHIRP: "sweep"}
PROFILES = {"quintic": ks.PROFILE_QUINTIC, "cycloidal": ks.PROFILE_CYCLOIDAL}
INTERPOLATIONS = ("zoh", "linear", "cubic")


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number (got {value!r})") from None
    if not math.isfinite(v):
        raise InputError(f"{name} must be finite (got {v})")
    return v


def _positive(name: str, value: float) -> float:
    v = _finite(name, value)
    if v <= 0:
        raise InputError(f"{name} must be > 0 (got {v:g})")
    return v


@dataclass(frozen=True)
class Signal:
    """A scalar signal of time, the sum of ``terms`` = ((kind, data), ...).

    Build one with :func:`constant`, :func:`table`, :func:`rest_to_rest`, :func:`sweep`
    or :func:`random_signal`; combine with ``+``, ``-`` and scalar ``*``.
    """

    terms: tuple[tuple[int, tuple[float, ...]], ...]

    def __add__(self, other: Signal) -> Signal:
        if isinstance(other, (int, float)):
            other = constant(other)
        if not isinstance(other, Signal):
            return NotImplemented
        return Signal(self.terms + other.terms)

    __radd__ = __add__

    def __mul__(self, k: float) -> Signal:
        if not isinstance(k, (int, float)) or isinstance(k, bool):
            return NotImplemented
        k = _finite("scale factor", k)
        return Signal(tuple((kind, _scaled(kind, data, k)) for kind, data in self.terms))

    __rmul__ = __mul__

    def __neg__(self) -> Signal:
        return self * -1.0

    def __sub__(self, other: Signal) -> Signal:
        return self + (-other)

    def _packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        kinds = np.array([k for k, _ in self.terms], dtype=np.int64)
        offs, pos, chunks = [], 0, []
        for _, d in self.terms:
            offs.append(pos)
            pos += len(d)
            chunks.append(np.asarray(d, float))
        data = np.concatenate(chunks) if chunks else np.zeros(0)
        return kinds, np.array(offs, dtype=np.int64), data

    def derivatives(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second time derivative at the times ``t`` (s)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        res = ks.eval_many(*self._packed(), np.ascontiguousarray(ts.ravel()))
        shape = np.shape(t)
        return tuple(res[:, i].reshape(shape) for i in range(3))  # type: ignore[return-value]

    def __call__(self, t) -> np.ndarray:
        """Value at the times ``t`` (s)."""
        return self.derivatives(t)[0]

    def breakpoints(self) -> np.ndarray:
        """Times where the signal or one of its first two derivatives jumps; adaptive
        integration ends a step on each of them."""
        pts: list[float] = []
        for kind, d in self.terms:
            if kind in (ks.ZOH, ks.LINEAR):
                m = int(d[0])
                pts.extend(d[1:1 + m])
            elif kind == ks.PPOLY:
                m = int(d[0])
                pts.extend([d[1], d[1 + m]])
            elif kind in (ks.PROFILE, ks.CHIRP):
                pts.extend([d[0], d[0] + d[1]])
        return np.unique(np.asarray(pts, dtype=float))

    def describe(self) -> str:
        """Short text for metadata, e.g. ``'sweep(A=1, 0.5-20 Hz, 0-10 s)'``."""
        parts = []
        for kind, d in self.terms:
            if kind == ks.CONST:
                parts.append(f"constant({d[0]:g})")
            elif kind in (ks.ZOH, ks.LINEAR, ks.PPOLY):
                m = int(d[0])
                t0, t1 = d[1], d[m if kind != ks.PPOLY else 1 + m]
                parts.append(f"{_KIND_NAMES[kind]}({m} samples, {t0:g}-{t1:g} s)")
            elif kind == ks.PROFILE:
                shape = [k for k, v in PROFILES.items() if v == int(d[3])][0]
                parts.append(f"rest-to-rest({shape}, {d[2]:g} over {d[0]:g}-{d[0] + d[1]:g} s)")
            elif kind == ks.CHIRP:
                meth = "log" if int(d[5]) == ks.CHIRP_LOG else "linear"
                parts.append(f"sweep({meth}, A={d[2]:g}, {d[3]:g}-{d[4]:g} Hz, "
                             f"{d[0]:g}-{d[0] + d[1]:g} s)")
        return " + ".join(parts) if parts else "0"


def _scaled(kind: int, data: tuple[float, ...], k: float) -> tuple[float, ...]:
    d = list(data)
    if kind == ks.CONST:
        d[0] *= k
    elif kind in (ks.ZOH, ks.LINEAR):
        m = int(d[0])
        d[1 + m:] = [v * k for v in d[1 + m:]]
    elif kind == ks.PPOLY:
        m = int(d[0])
        d[2 + m:] = [v * k for v in d[2 + m:]]
    elif kind in (ks.PROFILE, ks.CHIRP):
        d[2] *= k
    return tuple(d)


def constant(value: float) -> Signal:
    """A constant signal."""
    return Signal(((ks.CONST, (_finite("constant value", value),)),))


def _times_values(t, values, name: str) -> tuple[np.ndarray, np.ndarray]:
    ts = np.asarray(t, dtype=float).ravel()
    vs = np.asarray(values, dtype=float).ravel()
    if ts.size != vs.size:
        raise InputError(f"{name}: times and values have different lengths "
                         f"({ts.size} and {vs.size})")
    if ts.size == 0:
        raise InputError(f"{name}: no samples")
    if not np.all(np.isfinite(ts)):
        raise InputError(f"{name}: times must be finite")
    bad = np.flatnonzero(~np.isfinite(vs))
    if bad.size:
        raise InputError(f"{name}: value {bad[0]} (t = {ts[bad[0]]:g} s) is not finite")
    dec = np.flatnonzero(np.diff(ts) <= 0)
    if dec.size:
        i = dec[0] + 1
        raise InputError(f"{name}: times must increase strictly; sample {i} has t = "
                         f"{ts[i]:g} s after {ts[i - 1]:g} s")
    return ts, vs


def table(t, values, interp: str = "zoh") -> Signal:
    """A sampled signal: ``interp`` = 'zoh' (hold each value until the next sample, what
    a D/A converter outputs), 'linear', or 'cubic' (not-a-knot spline, with continuous
    first and second derivatives; use it for prescribed motion).  Outside the samples the
    first / last value is held."""
    if interp not in INTERPOLATIONS:
        raise InputError(f"interp must be one of {', '.join(INTERPOLATIONS)} (got {interp!r})")
    ts, vs = _times_values(t, values, "table")
    m = ts.size
    if interp == "zoh":
        return Signal(((ks.ZOH, tuple([float(m), *ts, *vs])),))
    if m < 2:
        raise InputError(f"table: {interp} interpolation needs at least 2 samples")
    if interp == "linear":
        return Signal(((ks.LINEAR, tuple([float(m), *ts, *vs])),))
    from scipy.interpolate import CubicSpline

    cs = CubicSpline(ts, vs, bc_type="not-a-knot" if m > 3 else "natural")
    coef = np.asarray(cs.c, float).T.ravel()  # per interval: c3, c2, c1, c0
    return Signal(((ks.PPOLY, tuple([float(m - 1), *ts, *coef])),))


def rest_to_rest(distance: float, duration: float, start: float = 0.0, *,
                 profile: str = "quintic") -> Signal:
    """A smooth move by ``distance`` from rest to rest over [start, start + duration].

    ``profile`` 'quintic' (s = 10 tau^3 - 15 tau^4 + 6 tau^5) or 'cycloidal'
    (s = tau - sin(2 pi tau) / (2 pi)); both start and end with zero rate and acceleration.
    """
    if profile not in PROFILES:
        raise InputError(f"profile must be one of {', '.join(PROFILES)} (got {profile!r})")
    return Signal(((ks.PROFILE, (_finite("start", start), _positive("duration", duration),
                                 _finite("distance", distance), float(PROFILES[profile]))),))


def sweep(amplitude: float, f0_hz: float, f1_hz: float, duration: float, start: float = 0.0,
          *, method: str = "linear", ramp: float = 0.0, phase: float = 0.0) -> Signal:
    """A sine sweep A w(t) sin(phi(t)) from ``f0_hz`` to ``f1_hz`` over ``duration`` s.

    ``method`` 'linear' or 'log' (exponential) frequency change; ``ramp`` s of raised-cosine
    fade in and out (w), which makes the signal and its derivatives start and end at zero
    (needed when it prescribes a joint angle).  Zero outside [start, start + duration].
    Equal frequencies give a single sine.
    """
    amplitude = _finite("amplitude", amplitude)
    f0 = _positive("f0_hz", f0_hz)
    f1 = _positive("f1_hz", f1_hz)
    T = _positive("duration", duration)
    ramp = _finite("ramp", ramp)
    if not 0 <= ramp <= T / 2:
        raise InputError(f"ramp must be between 0 and duration/2 = {T / 2:g} s (got {ramp:g})")
    if method not in ("linear", "log"):
        raise InputError(f"method must be 'linear' or 'log' (got {method!r})")
    code = ks.CHIRP_LOG if method == "log" else ks.CHIRP_LINEAR
    return Signal(((ks.CHIRP, (_finite("start", start), T, amplitude, f0, f1, float(code),
                               ramp, _finite("phase", phase))),))


def random_signal(rms: float, band_hz: Sequence[float], duration: float, fs: float, *,
                  seed: int = 0, start: float = 0.0, interp: str = "zoh",
                  ramp: float = 0.0) -> Signal:
    """Band-limited random signal: seeded white Gaussian noise sampled at ``fs`` Hz,
    band-pass filtered to ``band_hz`` = (f_lo, f_hi) Hz (4th-order Butterworth, zero phase),
    scaled to ``rms``, optionally faded in and out over ``ramp`` s, held ('zoh', what a D/A
    converter outputs) or splined ('cubic', smooth enough to prescribe a joint angle).
    f_lo = 0 gives a low-pass signal.
    """
    from scipy.signal import butter, sosfiltfilt

    rms = _finite("rms", rms)
    T = _positive("duration", duration)
    fs = _positive("fs", fs)
    try:
        lo, hi = (float(v) for v in band_hz)
    except (TypeError, ValueError):
        raise InputError(f"band_hz must be two frequencies (f_lo, f_hi) in Hz "
                         f"(got {band_hz!r})") from None
    if not (0 <= lo < hi < fs / 2):
        raise InputError(f"band_hz must satisfy 0 <= f_lo < f_hi < fs/2 = {fs / 2:g} Hz "
                         f"(got {lo:g}, {hi:g})")
    ramp = _finite("ramp", ramp)
    if not 0 <= ramp <= T / 2:
        raise InputError(f"ramp must be between 0 and duration/2 = {T / 2:g} s (got {ramp:g})")
    n = int(round(T * fs)) + 1
    if n < 8:
        raise InputError(f"random_signal: duration * fs gives only {n} samples")
    rng = np.random.default_rng(seed)
    pad = int(fs / max(hi - lo, 1e-9) * 4) + 64  # let the filter settle outside the record
    white = rng.standard_normal(n + 2 * pad)
    if lo > 0:
        sos = butter(4, [lo, hi], btype="bandpass", fs=fs, output="sos")
    else:
        sos = butter(4, hi, btype="lowpass", fs=fs, output="sos")
    v = sosfiltfilt(sos, white)[pad:pad + n]
    v *= rms / max(float(np.sqrt(np.mean(v**2))), 1e-300)
    ts = start + np.arange(n) / fs
    if ramp > 0:
        tau = ts - start
        w = np.ones(n)
        k = math.pi / ramp
        w[tau < ramp] = 0.5 * (1 - np.cos(k * tau[tau < ramp]))
        late = tau > T - ramp
        w[late] = 0.5 * (1 - np.cos(k * (T - tau[late])))
        v *= w
    return table(ts, v, interp)
