"""Modal parameters with confidence intervals (the stabilization chart: :mod:`.order`).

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

__all__ = ["Mode", "modes_from_poles"]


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
