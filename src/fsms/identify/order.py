"""Model order: the stabilization chart, rational fits of growing order with the poles that
stay put flagged, and :func:`select_order`, the automatic choice behind ``fsms identify
--n-poles auto``.

Above :mod:`.fit` (it fits) and :mod:`.modal` (a fit's modes): neither imports it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .._deprecation import renamed_band
from ..errors import InputError
from .fit import MAX_FIT_ORDER, fit_tf

__all__ = ["OrderChoice", "StabilizationChart", "select_order", "stabilization"]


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


# ---------------------------------------------------------------- automatic order


@dataclass(frozen=True)
class OrderChoice:
    """The order :func:`select_order` chose, the fit at that order and why.

    ``candidates`` has one entry per order tried: poles, zeros, the physical modes (Hz),
    the spurious and out-of-band ones, and for information the noise-weighted cost and
    BIC (not used for the choice: docs/decisions.md, ORD17-1).
    """

    n_poles: int
    n_zeros: int
    n_modes: int
    fit: object
    reason: str
    candidates: tuple[dict, ...] = field(default=())

    def to_dict(self) -> dict:
        return {"n_poles": self.n_poles, "n_zeros": self.n_zeros, "n_modes": self.n_modes,
                "method": "stabilization", "reason": self.reason,
                "candidates": list(self.candidates)}


def _zeros_for(n_poles: int, discrete: bool, zero_excess: int | None) -> int:
    """Numerator order for ``n_poles``: ``n_poles + zero_excess``; by default proper in
    discrete time (``B(z)`` of the degree of ``A(z)``: a sampled system's direct
    feed-through) and strictly proper in continuous time (``n_poles - 1``)."""
    e = (0 if discrete else -1) if zero_excess is None else int(zero_excess)
    return max(0, n_poles + e)


def _persists(m, nxt, f_tol: float, zeta_tol: float) -> bool:
    return any(abs(o.omega - m.omega) < f_tol * m.omega
               and abs(o.zeta - m.zeta) < zeta_tol * abs(m.zeta) for o in nxt)


def select_order(frf, *, output: int | str = 0, fmin_hz: float | None = None,
                 fmax_hz: float | None = None, discrete: bool = False,
                 zero_excess: int | None = None, max_modes: int = 8, patience: int = 2,
                 f_tol: float = 0.01, zeta_tol: float = 0.2, **fit_kw) -> OrderChoice:
    """Choose the number of poles of :func:`~fsms.identify.fit_tf` by stabilization.

    Fits ``2 m`` poles (``m = 1, 2, ...`` complex pairs; zeros by ``zero_excess``, see
    :func:`_zeros_for`) by maximum likelihood and counts the **physical** modes of each:
    inside the fitted band, not spurious (:attr:`~fsms.identify.modal.Mode.spurious`:
    damping at the stability bound or an interval that does not bound it), and staying put
    when one more pair is added (a mode of the next order within ``f_tol`` in frequency and
    ``zeta_tol`` in damping, relative).  The chosen order is the smallest that reaches the
    largest count; the search stops ``patience`` orders after the count last grew (or at
    ``max_modes`` pairs).  An excess order's poles go to noise, to out-of-band dynamics or
    cancel against zeros: they are spurious, out of band, or move at the next order.
    """
    max_modes = int(max_modes)
    if not 1 <= max_modes <= MAX_FIT_ORDER // 2:
        raise InputError(f"max_modes must be between 1 and {MAX_FIT_ORDER // 2} "
                         f"(got {max_modes})")
    fits, counts = [], []
    best = 0

    # the candidates start from SK alone (one NLS per order; init='auto' adds a start per
    # missing pair, the slow part at excess orders); the chosen order is refitted as asked
    cand_kw = {"init": "sk", **fit_kw}

    def fit(m, **kw):
        n = 2 * m
        with warnings.catch_warnings():
            # an excess order's NLS may stop early: that order is judged by its modes
            warnings.simplefilter("ignore", RuntimeWarning)
            return fit_tf(frf, n, _zeros_for(n, discrete, zero_excess), output=output,
                          fmin_hz=fmin_hz, fmax_hz=fmax_hz, discrete=discrete,
                          **(kw or cand_kw))

    def lines_limit(m):  # more parameters than real data: stop
        n = 2 * m
        return 2 * fits[0].w.size <= n + _zeros_for(n, discrete, zero_excess) + 1

    fits.append(fit(1))
    f_lo, f_hi = float(fits[0].w.min()), float(fits[0].w.max())
    m = 1
    while True:
        if m + 1 > max_modes + 1 or lines_limit(m + 1):
            nxt = None
        else:
            fits.append(fit(m + 1))
            nxt = fits[m].modes
        cur = fits[m - 1].modes
        phys = [md for md in cur if f_lo <= md.omega <= f_hi and not md.spurious
                and nxt is not None and _persists(md, nxt, f_tol, zeta_tol)]
        counts.append(phys)
        if len(phys) > len(counts[best]):
            best = m - 1
        if nxt is None or m >= max_modes or m - 1 - best >= patience:
            break
        m += 1
    cands = []
    for k, phys in enumerate(counts):
        res = fits[k]
        cands.append({
            "n_poles": 2 * (k + 1), "n_zeros": _zeros_for(2 * (k + 1), discrete, zero_excess),
            "physical_hz": [md.f_hz for md in phys],
            "spurious_hz": [md.f_hz for md in res.modes if md.spurious],
            "out_of_band_hz": [md.f_hz for md in res.modes
                               if not f_lo <= md.omega <= f_hi and not md.spurious],
            **_information(res)})
    chosen = fits[best]
    if cand_kw != fit_kw:
        chosen = fit(best + 1, init="auto", **fit_kw)
    n = 2 * (best + 1)
    phys = counts[best]
    more = cands[best + 1:]
    if not phys:  # nothing to read the order off: say so rather than claim a choice
        why = (f"no mode stays put from one order to the next (f within {100 * f_tol:g} %, "
               f"zeta within {100 * zeta_tol:g} %) up to {cands[-1]['n_poles']} poles: "
               f"the record does not show its order; {n} poles used, give --n-poles")
        return OrderChoice(n, _zeros_for(n, discrete, zero_excess), 0, chosen, why,
                           tuple(cands))
    why = (f"{n} poles: {len(phys)} mode(s) ({', '.join(f'{md.f_hz:.4g}' for md in phys)} Hz) "
           f"in the band, bounded, and staying put at {n + 2} poles (f within "
           f"{100 * f_tol:g} %, zeta within {100 * zeta_tol:g} %)")
    if more:
        why += (f"; {', '.join(str(c['n_poles']) for c in more)} poles add no such mode "
                "(their extra poles are spurious, out of band or move with the order)")
    return OrderChoice(n, _zeros_for(n, discrete, zero_excess), len(phys), chosen, why,
                       tuple(cands))


def _information(res) -> dict:
    """Noise-weighted cost ``sum |G - H|**2 / sigma**2`` and BIC ``cost + k ln(2K)`` of a
    fit (for the record; the choice does not use them)."""
    sig = res.info.get("sigma")
    if sig is None:
        return {}
    cost = float(np.sum(np.abs(res.residuals / sig) ** 2))
    k, n = res.params.size, 2 * res.w.size
    return {"cost": cost, "bic": cost + k * math.log(n), "chi2_reduced": res.chi2_reduced}
