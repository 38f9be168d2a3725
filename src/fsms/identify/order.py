"""Model order: the stabilization chart, rational fits of growing order with the poles that
stay put flagged.

Above :mod:`.fit` (it fits) and :mod:`.modal` (a fit's modes): neither imports it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._deprecation import renamed_band
from ..errors import InputError
from .fit import fit_tf

__all__ = ["StabilizationChart", "stabilization"]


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
