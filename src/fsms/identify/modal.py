"""Modal parameters with confidence intervals, and the stabilization chart.

A :class:`Mode` holds a natural frequency (rad/s) and damping ratio with their standard
deviations; intervals are normal-theory ``estimate +- z sd`` at the stored confidence level
(0.90 by default; Student t with ``dof`` degrees of freedom), the damping interval symmetric
in ``log(zeta)`` so that it stays above 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm, t

from .._deprecation import renamed_band
from ..errors import InputError

__all__ = ["Mode", "StabilizationChart", "modes_from_poles", "stabilization"]


@dataclass(frozen=True)
class Mode:
    """One lightly damped mode: ``s = -zeta omega +- i omega sqrt(1 - zeta**2)``.

    Attributes
    ----------
    omega : float
        Natural frequency in rad/s.
    zeta : float
        Damping ratio (dimensionless).
    omega_std, zeta_std : float
        Standard deviations (NaN if unknown).
    level : float
        Confidence level of the intervals ``omega_ci``, ``f_ci``, ``zeta_ci``.
    dof : float
        Degrees of freedom of the standard deviations (Student-t intervals; inf = normal).
    """

    omega: float
    zeta: float
    omega_std: float = math.nan
    zeta_std: float = math.nan
    level: float = 0.90
    dof: float = math.inf

    @property
    def f_hz(self) -> float:
        return self.omega / (2 * math.pi)

    @property
    def _z(self) -> float:
        q = 0.5 + self.level / 2
        return float(norm.ppf(q) if not math.isfinite(self.dof) else t.ppf(q, self.dof))

    @property
    def omega_ci(self) -> tuple[float, float]:
        h = self._z * self.omega_std
        return (self.omega - h, self.omega + h)

    @property
    def f_ci(self) -> tuple[float, float]:
        lo, hi = self.omega_ci
        return (lo / (2 * math.pi), hi / (2 * math.pi))

    @property
    def zeta_ci(self) -> tuple[float, float]:
        """Interval for ``zeta``, symmetric in ``log(zeta)`` (delta method, ``sd(log zeta) =
        zeta_std / zeta``): always inside (0, inf), and for ``zeta_std << zeta`` the same as
        ``zeta +- z zeta_std``.  A non-positive estimate gets the plain symmetric interval."""
        h = self._z * self.zeta_std
        if not (self.zeta > 0 and math.isfinite(h)):
            return (self.zeta - h, self.zeta + h)
        r = math.exp(min(h / self.zeta, 700.0))  # sd >> zeta: (~0, huge), still finite
        return (self.zeta / r, self.zeta * r)

    def to_dict(self) -> dict:
        def clean(v):
            return None if not math.isfinite(v) else float(v)
        return {"f_hz": clean(self.f_hz), "zeta": clean(self.zeta),
                "f_ci": [clean(v) for v in self.f_ci],
                "zeta_ci": [clean(v) for v in self.zeta_ci],
                "f_std_hz": clean(self.omega_std / (2 * math.pi)),
                "zeta_std": clean(self.zeta_std), "level": self.level}


def modes_from_poles(poles, *, min_imag: float = 0.0) -> list[Mode]:
    """Modes (no uncertainty) of the complex poles with positive imaginary part, by frequency."""
    poles = np.asarray(poles, dtype=complex)
    out = [Mode(float(abs(p)), float(-p.real / abs(p))) for p in poles
           if p.imag > min_imag]
    return sorted(out, key=lambda m: m.omega)


@dataclass(frozen=True)
class StabilizationChart:
    """Poles of fits of increasing order; ``stable[i][k]`` flags pole k of ``orders[i]``.

    A pole is stable when a pole of the previous order lies within ``f_tol`` (relative) in
    frequency and ``zeta_tol`` (relative) in damping.
    """

    orders: tuple[int, ...]
    f_hz: tuple[np.ndarray, ...]
    zeta: tuple[np.ndarray, ...]
    stable: tuple[np.ndarray, ...]
    frf: object = None
    output: int = 0

    def to_dict(self) -> dict:
        """Plain data: per order the poles' frequencies (Hz), damping and stability flags."""
        return {"orders": list(self.orders), "output": self.output,
                "f_hz": [np.asarray(f).tolist() for f in self.f_hz],
                "zeta": [np.asarray(z).tolist() for z in self.zeta],
                "stable": [np.asarray(s).astype(bool).tolist() for s in self.stable]}


def stabilization(frf, orders=range(2, 21, 2), *, output: int | str = 0,
                  fmin_hz: float | None = None, fmax_hz: float | None = None,
                  f_tol: float = 0.01, zeta_tol: float = 0.05, **deprecated) -> StabilizationChart:
    """Fit rational models of each order (Levy + Sanathanan-Koerner) and flag stable poles.

    Use it to choose a model order: physical modes stay put as the order grows, noise poles
    wander.  ``orders`` are denominator orders; the numerator has order ``n - 1``.
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "stabilization")
    from .fit import fit_tf

    sel = frf.select(fmin_hz, fmax_hz) if (fmin_hz is not None or fmax_hz is not None) else frf
    fs_l, zs_l, st_l, used = [], [], [], []
    prev_f = prev_z = None
    for n in orders:
        n = int(n)
        if n < 1:
            raise InputError(f"orders must be >= 1 (got {n})")
        res = fit_tf(sel, n, n - 1, output=output, method="sk", stable=False)
        f = np.array([m.f_hz for m in res.modes])
        z = np.array([m.zeta for m in res.modes])
        if prev_f is None or prev_f.size == 0 or f.size == 0:
            st = np.zeros(f.size, bool)
        else:
            df = np.abs(f[:, None] - prev_f[None, :]) / prev_f[None, :]
            dz = np.abs(z[:, None] - prev_z[None, :]) / np.maximum(np.abs(prev_z[None, :]),
                                                                    1e-12)
            st = np.any((df < f_tol) & (dz < zeta_tol), axis=1)
        fs_l.append(f)
        zs_l.append(z)
        st_l.append(st)
        used.append(n)
        prev_f, prev_z = f, z
    return StabilizationChart(tuple(used), tuple(fs_l), tuple(zs_l), tuple(st_l), sel,
                              sel.output_index(output))
