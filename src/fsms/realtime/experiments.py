"""Ready experiment procedures for the real-time loop, and their quick analyses.

An :class:`Experiment` tells the loop, every cycle, what to add to the controller's
command, whether the controller's command is applied, and when to tap the beam:

``none`` (:class:`Experiment`)
    the controller alone.
``noise`` (:class:`NoiseExcitation`)
    random-noise excitation of the joint for identification (paper section 5): Gaussian
    noise band-limited to ``[f_lo, f_hi]`` Hz with ``rms`` volts on ``Va``, plus a weak
    proportional term ``-centering * K_tach * q_r1`` that keeps the joint from drifting
    (time constant ``1/centering`` s, far below the modes).  The log feeds
    ``fsms frf``/``fsms identify`` directly (input ``Va``, outputs ``gauge``, ``pot``,
    ``acc``).
``decay`` (:class:`DecayTest`)
    impulse-decay test (Figs. 8-9): the rig at rest, one tap of ``impulse`` N s on the
    beam tip at ``t_tap`` s, then the free (``--law off``) or controlled decay.  The log
    feeds ``fsms damping LOG --signal tip_displacement`` directly.
    :func:`fsms.realtime.procedures.fig89` runs it twice, controller off and on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = ["EXPERIMENTS", "DecayTest", "Experiment", "NoiseExcitation", "decay_damping",
           "make_experiment", "noise_modes"]

EXPERIMENTS = ("none", "noise", "decay")


class Experiment:
    """No excitation, controller always on (the base class: override :meth:`at`)."""

    name = "none"

    def prepare(self, rate_hz: float, duration: float, rig) -> None:
        self.rate_hz = float(rate_hz)
        self.duration = float(duration)

    def at(self, k: int, t: float, est: Mapping[str, float]) -> tuple[float, bool, float]:
        """(excitation V added to Va, controller applied?, tap impulse N s or 0) at cycle k."""
        return 0.0, True, 0.0

    def config(self) -> dict[str, Any]:
        return {"name": self.name}

    def analyse(self, log) -> dict[str, Any]:
        """A quick look at the finished run (the real analyses: fsms identify/damping)."""
        return {}


class NoiseExcitation(Experiment):
    """Band-limited Gaussian noise on Va (see module docstring)."""

    name = "noise"

    def __init__(self, rms: float = 0.5, f_lo: float = 0.5, f_hi: float = 60.0,
                 centering: float = 0.5, seed: int | None = None,
                 controller: bool = True):
        problems = []
        if not (rms > 0 and math.isfinite(rms)):
            problems.append(f"experiment.rms must be > 0 V (got {rms})")
        if not (0 <= f_lo < f_hi):
            problems.append(f"experiment band must satisfy 0 <= f_lo < f_hi (got {f_lo}, {f_hi})")
        if not (centering >= 0):
            problems.append(f"experiment.centering must be >= 0 1/s (got {centering})")
        if problems:
            raise InputError("; ".join(problems))
        self.rms, self.f_lo, self.f_hi = float(rms), float(f_lo), float(f_hi)
        self.centering = float(centering)
        self.seed = seed
        self.controller = bool(controller)

    def prepare(self, rate_hz, duration, rig) -> None:
        from scipy import signal as sg

        super().prepare(rate_hz, duration, rig)
        if self.f_hi >= rate_hz / 2:
            raise InputError(f"experiment.f_hi {self.f_hi:g} Hz must be below half the loop "
                             f"rate ({rate_hz / 2:g} Hz)")
        n = int(math.ceil(duration * rate_hz)) + 2
        rng = np.random.default_rng(self.seed)
        white = rng.standard_normal(n + int(2 * rate_hz))
        band = [self.f_hi] if self.f_lo <= 0 else [self.f_lo, self.f_hi]
        sos = sg.butter(4, band, btype="lowpass" if self.f_lo <= 0 else "bandpass",
                        fs=rate_hz, output="sos")
        x = sg.sosfilt(sos, white)[int(2 * rate_hz):]  # drop the filter's start-up
        self._u = (x / np.std(x) * self.rms).tolist()
        self._kc = self.centering * (rig.servo.tach_gain if rig.servo else 1.0)

    def at(self, k, t, est):
        u = self._u[k] if k < len(self._u) else 0.0
        q = est.get("q_r1", 0.0)
        if self._kc and math.isfinite(q):
            u -= self._kc * q
        return u, self.controller, 0.0

    def config(self):
        return {"name": self.name, "rms_V": self.rms, "band_hz": [self.f_lo, self.f_hi],
                "centering_per_s": self.centering, "seed": self.seed,
                "controller": self.controller}

    def analyse(self, log):
        return {"modes_hz": noise_modes(log)}


class DecayTest(Experiment):
    """One tap of ``impulse`` N s on the beam tip at ``t_tap`` s, then the decay."""

    name = "decay"

    def __init__(self, impulse: float = 0.15, t_tap: float = 0.5):
        if not (math.isfinite(impulse) and impulse != 0):
            raise InputError(f"experiment.impulse must be a non-zero N s (got {impulse})")
        if not (t_tap >= 0):
            raise InputError(f"experiment.t_tap must be >= 0 s (got {t_tap})")
        self.impulse = float(impulse)
        self.t_tap = float(t_tap)
        self._done = False

    def prepare(self, rate_hz, duration, rig):
        super().prepare(rate_hz, duration, rig)
        if self.t_tap >= duration:
            raise InputError(f"experiment.t_tap {self.t_tap:g} s must fall inside the run "
                             f"(--duration {duration:g} s)")
        self._k_tap = int(math.ceil(self.t_tap * rate_hz - 1e-9))

    def at(self, k, t, est):
        return 0.0, True, (self.impulse if k == self._k_tap else 0.0)

    def config(self):
        return {"name": self.name, "impulse_Ns": self.impulse, "t_tap_s": self.t_tap}

    def analyse(self, log):
        try:
            f, z, n = decay_damping(log.t, log["tip_displacement"], self.t_tap, log.fs)
        except ValueError as exc:  # e.g. a run too short to see the decay
            return {"not_analysed": str(exc)}
        return {"f_hz": f, "zeta": z, "peaks": n}


def make_experiment(name: str | None, options: Mapping[str, Any] | None = None,
                    seed: int | None = None) -> Experiment:
    """An experiment by name with options from an ``[experiment]`` table."""
    options = dict(options or {})
    options.pop("name", None)
    if name in (None, "none"):
        if options:
            raise InputError(f"experiment 'none' takes no options (got {', '.join(options)})")
        return Experiment()
    classes = {"noise": NoiseExcitation, "decay": DecayTest}
    if name not in classes:
        raise InputError(f"--experiment: unknown experiment {name!r}; expected one of "
                         f"{', '.join(EXPERIMENTS)}")
    cls = classes[name]
    import inspect

    known = [p for p in inspect.signature(cls).parameters]
    bad = [k for k in options if k not in known]
    if bad:
        raise InputError(f"experiment '{name}': unknown option(s) {', '.join(bad)} "
                         f"(known: {', '.join(known)})")
    if name == "noise" and seed is not None and "seed" not in options:
        options["seed"] = seed
    try:
        return cls(**options)
    except TypeError as exc:
        raise InputError(f"experiment '{name}': {exc}") from None


# ---------------------------------------------------------------- quick analyses


def decay_damping(t, x, t_tap: float, fs: float, *, band: tuple[float, float] | None = None,
                  upper: float = 0.8, lower: float = 0.1) -> tuple[float, float, int]:
    """(frequency Hz, damping ratio, peaks used) of the dominant mode of a decay after
    ``t_tap``: band-pass around the strongest spectral peak, then a straight line through
    the log of the peaks between ``upper`` and ``lower`` of the largest one (logarithmic
    decrement).  A quick, independent check of ``fsms damping``."""
    from scipy import signal as sg

    t = np.asarray(t, float)
    x = np.asarray(x, float)
    sel = (t > t_tap) & np.isfinite(x)
    t, x = t[sel], x[sel] - np.median(x[sel])
    if x.size < 64:
        raise InputError("decay: too few samples after the tap")
    if band is None:
        spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
        f = np.fft.rfftfreq(x.size, 1 / fs)
        spec[f < 0.3] = 0
        f0 = float(f[np.argmax(spec)])
        band = (0.5 * f0, min(1.8 * f0, 0.45 * fs))
    sos = sg.butter(2, band, btype="bandpass", fs=fs, output="sos")
    y = sg.sosfiltfilt(sos, x)
    pk, _ = sg.find_peaks(y)
    if pk.size < 4:
        raise InputError("decay: fewer than 4 peaks")
    a = y[pk]
    top = np.argmax(a)
    pk, a = pk[top:], a[top:]
    keep = (a <= upper * a[0] * 1.0001) & (a >= lower * a[0])
    pk, a = pk[keep], a[keep]
    if pk.size < 4:
        raise InputError("decay: fewer than 4 peaks between the amplitude bounds")
    tp = t[pk]
    slope, _ = np.polyfit(tp, np.log(a), 1)
    wd = 2 * np.pi * (pk.size - 1) / (tp[-1] - tp[0])
    sigma = -slope
    wn = math.hypot(sigma, wd)
    return wn / (2 * np.pi), sigma / wn, int(pk.size)


def noise_modes(log, input: str = "Va", output: str = "gauge", fmax: float = 60.0,
                n: int = 2) -> list[float]:
    """Frequencies (Hz) of the ``n`` strongest resonances of H1(output/input), peak-picked
    with a parabolic fit on the log magnitude (a quick check of ``fsms identify``)."""
    from scipy import signal as sg

    u, y, fs = np.asarray(log[input]), np.asarray(log[output]), log.fs
    nper = int(min(u.size // 4, 2 ** int(np.log2(max(256, 40 * fs)))))
    f, Puu = sg.welch(u, fs, nperseg=nper)
    _, Puy = sg.csd(u, y, fs, nperseg=nper)
    H = np.abs(Puy / np.where(Puu > 0, Puu, np.inf))
    sel = (f > 0.5) & (f < fmax)
    f, L = f[sel], np.log(H[sel] + 1e-300)
    pk, prop = sg.find_peaks(L, prominence=0.5)
    order = np.argsort(prop["prominences"])[::-1][:n]
    out = []
    for i in sorted(pk[order]):
        if 0 < i < L.size - 1:
            d = (L[i - 1] - L[i + 1]) / (2 * (L[i - 1] - 2 * L[i] + L[i + 1]))
            out.append(float(f[i] + d * (f[1] - f[0])))
        else:
            out.append(float(f[i]))
    return out
