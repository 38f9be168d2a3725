"""Modal parameters with confidence intervals (the stabilization chart: :mod:`.order`).

A :class:`Mode` holds a natural frequency (rad/s) and damping ratio with their standard
deviations; intervals at the stored confidence level (0.90 by default; Student t with
``dof`` degrees of freedom) follow the one convention of :mod:`.uncertainty`: symmetric in
``log f`` and ``log zeta`` (both positive by nature), ``x exp(+-z sd / x)``.

A mode the data do not determine is flagged (:attr:`Mode.spurious`): its damping at the
stability bound (below :data:`ZETA_FLOOR`), or an interval that does not bound it (relative
standard deviation above :data:`MAX_REL_SD`; printed as "unbounded", ``null`` in JSON).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .uncertainty import critical_value, interval

__all__ = ["MAX_REL_SD", "ZETA_FLOOR", "Mode", "format_interval", "modes_from_poles"]

#: damping below this sits at the fits' stability bound (1e-9): no structure damps this
#: little, the mode is the fit's, not the data's
ZETA_FLOOR = 1e-6
#: a relative standard deviation above this leaves the order of magnitude open: the 90 %
#: interval spans more than a factor 5 (exp(2 x 1.645 x 0.5)) -- "unbounded"
MAX_REL_SD = 0.5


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
        return critical_value(self.level, self.dof)

    @property
    def omega_ci(self) -> tuple[float, float]:
        """Interval for ``omega``, symmetric in ``log(omega)`` (:func:`.uncertainty.interval`)."""
        return interval(self.omega, self.omega_std, self._z)

    @property
    def f_ci(self) -> tuple[float, float]:
        lo, hi = self.omega_ci
        return (lo / (2 * math.pi), hi / (2 * math.pi))

    @property
    def zeta_ci(self) -> tuple[float, float]:
        """Interval for ``zeta``, symmetric in ``log(zeta)`` (delta method, ``sd(log zeta) =
        zeta_std / zeta``): always inside (0, inf), and for ``zeta_std << zeta`` the same as
        ``zeta +- z zeta_std``.  A non-positive estimate gets the plain symmetric interval."""
        return interval(self.zeta, self.zeta_std, self._z)

    @staticmethod
    def _unbounded(v: float, sd: float) -> bool:
        return math.isinf(sd) or (math.isfinite(sd) and v > 0 and sd > MAX_REL_SD * v)

    @property
    def f_unbounded(self) -> bool:
        """The frequency's interval does not bound it (infinite or relative sd > MAX_REL_SD)."""
        return self._unbounded(self.omega, self.omega_std)

    @property
    def zeta_unbounded(self) -> bool:
        """The damping's interval does not bound it (see :attr:`f_unbounded`)."""
        return self._unbounded(self.zeta, self.zeta_std)

    @property
    def at_bound(self) -> bool:
        """Damping at (or beyond) the stability bound: below :data:`ZETA_FLOOR`."""
        return self.zeta < ZETA_FLOOR

    @property
    def flags(self) -> tuple[str, ...]:
        """Why the mode is spurious (empty: it is not)."""
        out = []
        if self.at_bound:
            out.append(f"damping {self.zeta:.2g} at the stability bound")
        if self.f_unbounded or self.zeta_unbounded:
            what = " and ".join(n for n, b in (("frequency", self.f_unbounded),
                                               ("damping", self.zeta_unbounded)) if b)
            out.append(f"{what} not bounded by the data (relative sd > {MAX_REL_SD:g})")
        return tuple(out)

    @property
    def spurious(self) -> bool:
        """Damping at the stability bound or an interval that does not bound the mode: a
        mode of the fit (noise, an excess order), not one the data determine."""
        return bool(self.flags)

    def to_dict(self) -> dict:
        def clean(v):
            return None if not math.isfinite(v) else float(v)

        def ci(pair, unbounded):
            return [None, None] if unbounded else [clean(v) for v in pair]
        return {"f_hz": clean(self.f_hz), "zeta": clean(self.zeta),
                "f_ci": ci(self.f_ci, self.f_unbounded),
                "zeta_ci": ci(self.zeta_ci, self.zeta_unbounded),
                "f_std_hz": clean(self.omega_std / (2 * math.pi)),
                "zeta_std": clean(self.zeta_std), "level": self.level,
                "spurious": self.spurious, "flags": list(self.flags)}


def format_interval(ci, spec: str = ".4g") -> str:
    """``"lo .. hi"`` of a JSON interval (:meth:`Mode.to_dict`), "unbounded" when null."""
    if ci is None or ci[0] is None or ci[1] is None:
        return "unbounded"
    return f"{ci[0]:{spec}} .. {ci[1]:{spec}}"


def modes_from_poles(poles, *, min_imag: float = 0.0) -> list[Mode]:
    """Modes (no uncertainty) of the complex poles with positive imaginary part, by frequency."""
    poles = np.asarray(poles, dtype=complex)
    out = [Mode(float(abs(p)), float(-p.real / abs(p))) for p in poles
           if p.imag > min_imag]
    return sorted(out, key=lambda m: m.omega)
