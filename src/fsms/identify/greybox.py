"""Grey-box identification: physical parameters fitted jointly to several measured FRFs.

:func:`fit_greybox` takes any callable ``model(theta)`` that returns the model's frequency
responses for a parameter vector -- python-control systems (one per FRF output, or one
SIMO system whose outputs follow the FRFs' outputs), or callables ``f(s)`` -- and minimizes
``sum |G(i w) - H|**2 / sigma**2`` over all FRFs and outputs with bounds.  Weights,
covariance and intervals come from :mod:`.uncertainty`, as for
:func:`fsms.identify.physical.fit_physical` (the fsms-model-backed wrapper: beam stiffness,
servo gains, sensor gains from ``fsms.params``): the delete-a-group jackknife when every FRF
keeps >= 4 Welch segment groups, else the sandwich ``(J'J)^-1 J'RJ (J'J)^-1`` with the
FRFs' line correlation (finite-difference Jacobian, log-parameters for positive
parameters), scaled by the reduced chi-square; intervals symmetric in the log of a
log-searched parameter.  Strongly correlated pairs are warned about.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .._deprecation import renamed_band
from ..errors import InputError
from .frf import FRF
from .uncertainty import (  # noqa: F401 - SearchSpace, conditioned_covariance: old home
    Block,
    SearchSpace,
    conditioned_covariance,
    critical_value,
    fit_weights,
    frf_group_residuals,
    interval,
    jackknife_covariance,
    jackknife_steps,
    lsq_covariance,
    strong_correlations,
)

__all__ = ["GreyBoxFit", "fit_greybox"]


@dataclass(frozen=True)
class GreyBoxFit:
    """Fitted physical parameters with standard deviations and intervals at ``level``
    (symmetric in the log of the ``log_scale`` parameters; Student t with ``dof`` degrees
    of freedom for the jackknife, ``covariance``)."""

    names: tuple[str, ...]
    params: np.ndarray
    std: np.ndarray
    cov: np.ndarray
    level: float
    fit_percent: tuple[float, ...]
    chi2_reduced: float
    converged: bool
    nfev: int
    log_scale: tuple[bool, ...] = ()
    covariance: str = "sandwich"
    dof: float = math.inf

    @property
    def ci(self) -> np.ndarray:
        log = np.array(self.log_scale, bool) if self.log_scale else False
        return np.column_stack(interval(self.params, self.std,
                                        critical_value(self.level, self.dof), log))

    def as_dict(self) -> dict:
        """Per parameter: value, std and interval (the ``params`` part of :meth:`to_dict`)."""
        return {n: {"value": float(v), "std": float(s), "ci": [float(a), float(b)]}
                for n, v, s, (a, b) in zip(self.names, self.params, self.std, self.ci)}

    def to_dict(self) -> dict:
        return {"params": self.as_dict(), "cov": self.cov.tolist(), "level": self.level,
                "fit_percent": list(self.fit_percent), "chi2_reduced": self.chi2_reduced,
                "converged": self.converged, "nfev": self.nfev,
                "covariance": self.covariance,
                "dof": self.dof if math.isfinite(self.dof) else None}


def _responses(obj, s: np.ndarray, n_expected: int) -> list[np.ndarray]:
    """Evaluate the model's output(s) at complex frequencies s."""
    items = list(obj) if isinstance(obj, (list, tuple)) else [obj]
    out: list[np.ndarray] = []
    for it in items:
        if callable(it) and not hasattr(it, "noutputs"):
            out.append(np.asarray(it(s), dtype=complex).reshape(-1, s.size))
            continue
        if hasattr(it, "noutputs"):  # python-control LTI (first input)
            if it.ninputs != 1 and it.noutputs * it.ninputs != 1:
                it = it[:, 0]
            resp = it.frequency_response(s.imag, squeeze=False)
            out.append(np.asarray(resp.complex, dtype=complex).reshape(it.noutputs, -1))
            continue
        out.append(np.asarray(it, dtype=complex).reshape(-1, s.size))
    rows = [r for a in out for r in a]
    if len(rows) != n_expected:
        raise InputError(f"the model returned {len(rows)} responses; expected {n_expected} "
                         f"(one per FRF output)")
    return rows


def fit_greybox(model: Callable[[np.ndarray], object], frfs: FRF | Sequence[FRF], x0,
                *, bounds=None, names: Sequence[str] | None = None,
                fmin_hz: float | None = None, fmax_hz: float | None = None,
                weighting: str = "variance", level: float = 0.90,
                max_nfev: int | None = None, **deprecated) -> GreyBoxFit:
    """Fit physical parameters of ``model`` jointly to the outputs of one or more FRFs.

    Parameters
    ----------
    model : callable
        ``model(theta) -> responses``: python-control systems (a sequence, one per output
        of all ``frfs`` in order, or one SIMO system), callables of ``s``, or arrays
        already evaluated at the FRF lines (``s = i w``, rad/s).
    frfs : FRF or sequence of FRF
    x0 : array
        Initial parameters (SI units).
    bounds : (lower, upper), optional
        Bounds per parameter; positive lower bounds make the search run in log scale.
    weighting : {'variance', 'none'}
        ``'variance'`` weights each line by the FRF's estimated standard deviation
        (the ML estimate for Gaussian errors on H); lines without one get the median.

    Returns
    -------
    GreyBoxFit
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "fit_greybox")
    frfs = [frfs] if isinstance(frfs, FRF) else list(frfs)
    if not frfs:
        raise InputError("give at least one FRF")
    x0 = np.asarray(x0, dtype=float)
    n_p = x0.size
    names = tuple(names) if names is not None else tuple(f"p{i}" for i in range(n_p))
    if len(names) != n_p:
        raise InputError(f"names has {len(names)} entries for {n_p} parameters")
    lo, hi = (np.full(n_p, -np.inf), np.full(n_p, np.inf)) if bounds is None else (
        np.broadcast_to(np.asarray(bounds[0], float), (n_p,)).copy(),
        np.broadcast_to(np.asarray(bounds[1], float), (n_p,)).copy())
    if np.any(lo >= hi) or np.any(x0 < lo) or np.any(x0 > hi):
        raise InputError("x0 must lie inside bounds, with lower < upper")
    band = fmin_hz is not None or fmax_hz is not None
    sel = [f.select(fmin_hz, fmax_hz) if band else f for f in frfs]
    s_list = [1j * f.w for f in sel]
    H_rows, sig_rows, s_rows, row_of = [], [], [], []
    for f, s in zip(sel, s_list):
        for k in range(f.n_outputs):
            H_rows.append(f.H[k])
            if weighting == "variance":  # the line's own variance: no smoothing
                sd = fit_weights(f, k, "variance", np.ones(f.f.size, bool), 1)[0]
            elif weighting == "none":
                sd = np.full(f.f.size, np.median(np.abs(f.H[k])) or 1.0)
            else:
                raise InputError(f"weighting must be 'variance' or 'none' (got {weighting!r})")
            sig_rows.append(sd)
            s_rows.append(s)
            row_of.append((f, k))
    sp = SearchSpace(x0, lo, hi)  # positive parameters are searched in log scale
    to_theta = sp.theta

    def model_rows(q):
        obj = model(to_theta(q))
        rows: list[np.ndarray] = []
        seq = isinstance(obj, (list, tuple))
        if seq and len(obj) == len(H_rows):  # one system per output row
            for it, s in zip(obj, s_rows):
                rows += _responses(it, s, 1)
        elif seq and len(obj) == len(sel):  # one system per FRF
            for it, f, s in zip(obj, sel, s_list):
                rows += _responses(it, s, f.n_outputs)
        elif len(sel) == 1:
            rows += _responses(obj, s_list[0], sel[0].n_outputs)
        else:
            raise InputError(f"the model must return one system per FRF ({len(sel)}) or per "
                             f"output ({len(H_rows)})")
        return rows

    def resid(q):
        rows = model_rows(q)
        # sd is the complex standard deviation: each of re/im has sd / sqrt(2)
        e = np.concatenate([(g - h) / sd * math.sqrt(2)
                            for g, h, sd in zip(rows, H_rows, sig_rows)])
        return np.concatenate([e.real, e.imag])

    sol = least_squares(resid, sp.q0, bounds=(sp.qlo, sp.qhi), x_scale="jac", method="trf",
                        jac="3-point", max_nfev=max_nfev or 100 * n_p, ftol=1e-12,
                        xtol=1e-12, gtol=1e-12)
    converged = bool(sol.status > 0)
    if not converged:
        warnings.warn(f"fit_greybox: did not converge in {sol.nfev} evaluations "
                      f"({sol.message})", RuntimeWarning, stacklevel=2)
    q = sol.x
    th = to_theta(q)
    r = sol.fun
    dof = max(1, r.size - n_p)
    chi2 = float(r @ r / dof)
    # the uncertainty core: sandwich with each FRF's line correlation, or the jackknife;
    # it takes the residuals block by block ([re; im] per output row)
    n_all = r.size // 2
    starts = np.cumsum([0] + [h.size for h in H_rows])
    order = np.concatenate([np.r_[a:b, n_all + a:n_all + b] for a, b in
                            zip(starts[:-1], starts[1:])])
    J = np.asarray(sol.jac)[order]
    cond = lsq_covariance(J, [Block(h.size, f.line_correlation) for h, (f, _) in
                              zip(H_rows, row_of)], chi2)
    cov_q, dof, how = cond.cov, math.inf, "sandwich"
    R = frf_group_residuals([(f, k, f.f, g, sd) for (f, k), g, sd in
                             zip(row_of, model_rows(q), sig_rows)], math.sqrt(2))
    if R is not None:
        cov_q, dof, how = jackknife_covariance(jackknife_steps(J, R)), R.shape[0] - 1, \
            "jackknife"
    D = sp.dtheta(q)  # d theta / d q
    cov = cov_q * np.outer(D, D)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    std[cond.insensitive | cond.unbounded] = np.inf
    for msg in strong_correlations(corr, names, 0.999):
        warnings.warn(f"fit_greybox: {msg}", RuntimeWarning, stacklevel=2)
    e_all = resid(q)
    n = e_all.size // 2
    e = (e_all[:n] + 1j * e_all[n:])
    fits = []
    pos = 0
    for h, sd in zip(H_rows, sig_rows):
        ek = e[pos: pos + h.size] * sd / math.sqrt(2)
        pos += h.size
        fits.append(float(100 * (1 - np.linalg.norm(ek) / np.linalg.norm(h - h.mean()))))
    return GreyBoxFit(names, th, std, cov, level, tuple(fits), chi2,
                      converged and math.isfinite(chi2), int(sol.nfev),
                      tuple(bool(b) for b in sp.logp), how, float(dof))

