"""Physical grey-box fit: parameters of an fsms rig fitted jointly to several sensors' FRFs.

:func:`fit_physical` takes a rig (:class:`fsms.params.Params`), measured FRFs of some of
the plant's outputs (``pot``, ``acc``, ``gauge``, ... of :func:`fsms.linear.plant`) from one
input, and the parameters to free as dotted paths into the rig file (``beam.E``,
``beam.damping_ratio``, ``servo.velocity_gain``, ``sensors.gauge_gain``,
``micro.links[0].mass``; ``beam.EI`` is the flexural rigidity, fitted as ``E`` with ``I``
held).  For each parameter vector the numeric model is re-bound to the new values (the
model structure -- formulation, links, modes -- does not change, so the compiled equations
are reused; a rebuild costs ~2 ms), linearized with the servo and sensor chain, and its
frequency response evaluated at the measured lines through a complex Schur form of the
state matrix.  The weighted errors of all sensors are minimized together with bounds
(``scipy.optimize.least_squares``); positive parameters are searched in log scale, so
their intervals stay positive.

Weights are the FRFs' own standard deviations (``FRF.variance``; for Welch estimates the
larger of a 31-line and a 5-line running median, so the weights do not follow each line's
own error yet keep the variance peaks of lightly damped modes), so sensors in different
units combine on their noise.  For a Welch FRF the model is compared after smoothing by the
window's spectral kernel (the expected value of H1, which removes the leakage bias of
lightly damped modes), as :func:`fsms.identify.fit_tf` does.  The covariance is a
delete-a-group jackknife over the Welch segment groups (one Gauss-Newton step per group;
Student-t intervals), or without groups the sandwich ``(J'J)^-1 J'RJ (J'J)^-1`` with the
per-line variances and the window's line correlation, scaled by ``max(1, chi2)``.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .._deprecation import renamed_band
from ..errors import InputError
from ..lti import zoh
from ..lti.statespace import PLANT_INPUTS, PLANT_OUTPUTS, plant
from ..model.compile import build_model
from ..names import canonical
from ..params import (
    Beam,
    Link,
    Lumped,
    Macro,
    ParamsError,
    Sensors,
    Servo,
    field_rules,
    load_params,
    params_from_dict,
    to_dict,
    to_toml,
)
from .fit import error_model_notes, fit_weights, sandwich, window_kernel
from .frf import (
    FRF,
    excited,
    frf_channels,
    frf_from_record,
    read_measurement,
    spectra_estimate,
)
from .frf_error import WelchErrorModel
from .greybox import SearchSpace, conditioned_covariance, strong_correlations

__all__ = ["PhysicalFit", "fit_physical", "greybox_file", "parameter_paths",
           "parse_free", "with_parameters"]

SAMPLING = ("continuous", "zoh")
# numeric fields that never change a linear frequency response
_NO_EFFECT = {"beam.width", "servo.voltage_limit", "sensors.pot_offset",
              "sensors.adc_range", "sensors.noise_pot", "sensors.noise_acc",
              "sensors.noise_gauge"}
_LINK = re.compile(r"^micro\.links\[(\d+)\]\.(\w+)$")


# ---------------------------------------------------------------- parameter paths


def parameter_paths(params) -> list[str]:
    """The dotted paths :func:`fit_physical` can free for this rig, in file order."""
    rules = field_rules()
    out: list[str] = []

    def add(prefix, cls, section):
        for f in fields(cls):
            path = f"{prefix}.{f.name}"
            if f.name in rules[section] and path not in _NO_EFFECT:
                out.append(path)

    if params.beam is not None:
        add("beam", Beam, "beam")
        out.insert(out.index("beam.I") + 1, "beam.EI")
    for i, _ in enumerate(params.links):
        add(f"micro.links[{i}]", Link, "link")
    add("macro", Macro, "macro")
    if params.lumped is not None:
        add("lumped", Lumped, "lumped")
    if params.servo is not None:
        add("servo", Servo, "servo")
    add("sensors", Sensors, "sensors")
    return out


def _locate(params, path: str):
    """(section object, field name, rule) of a path; ValueError naming the valid paths."""
    valid = parameter_paths(params)
    if path not in valid:
        hint = ""
        if path.startswith("micro.links") and _LINK.match(path) is None:
            hint = " (links are written micro.links[0].mass)"
        raise InputError(f"unknown parameter '{path}'{hint}; valid for this rig: "
                         f"{', '.join(valid)}")
    if path == "beam.EI":
        return params.beam, "EI", "pos"
    m = _LINK.match(path)
    if m:
        return params.links[int(m.group(1))], m.group(2), field_rules()["link"][m.group(2)]
    section, name = path.split(".")
    return getattr(params, section), name, field_rules()[section][name]


def with_parameters(params, values: Mapping[str, float]):
    """A copy of ``params`` with the given paths set, e.g. ``{"beam.EI": 23.2,
    "micro.links[0].mass": 0.5}`` (validated: ParamsError if the rig is not valid)."""
    for path in values:
        _locate(params, path)
    return _with_values(params, values)


def _with_values(params, values: Mapping[str, float]):
    values = dict(values)
    if "beam.EI" in values:
        ei = values.pop("beam.EI")
        inertia = values.get("beam.I", params.beam.I)
        values["beam.E"] = ei / inertia
    data = to_dict(params)
    for path, v in values.items():
        m = _LINK.match(path)
        if m:
            data["micro"]["links"][int(m.group(1))][m.group(2)] = float(v)
        else:
            section, name = path.split(".")
            data[section][name] = float(v)
    return params_from_dict(data, source=params.name)


def parse_free(items: Sequence[str]) -> dict[str, tuple[float, float] | None]:
    """``['beam.E', 'servo.tach_gain=0.5:2']`` -> ``{'beam.E': None, 'servo.tach_gain':
    (0.5, 2.0)}`` (the command line's ``--free PATH[=LO:HI]``)."""
    out: dict[str, tuple[float, float] | None] = {}
    for item in items:
        path, sep, rng = item.partition("=")
        path = path.strip()
        if not sep:
            out[path] = None
            continue
        lo, colon, hi = rng.partition(":")
        try:
            if not colon:
                raise InputError
            out[path] = (float(lo), float(hi))
        except ValueError:
            raise InputError(f"--free {item!r}: expected PATH or PATH=LO:HI (e.g. "
                             f"beam.E=5e10:9e10)") from None
    return out


def _bounds(params, free) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    if isinstance(free, str):
        free = [free]
    if not isinstance(free, Mapping):
        free = {p: None for p in free}
    if not free:
        raise InputError("give at least one parameter to fit (free)")
    names = list(free)
    if "beam.EI" in free and ("beam.E" in free or "beam.I" in free):
        raise InputError("free beam.EI or beam.E / beam.I, not both (EI = E * I)")
    x0, lo, hi = [], [], []
    for path in names:
        obj, attr, rule = _locate(params, path)
        v = float(getattr(obj, attr))
        b = free[path]
        if b is None:  # a decade either way
            if v == 0:
                raise InputError(f"give bounds for {path}: its value is 0")
            b = (v / 10, v * 10) if v > 0 else (v * 10, v / 10)
        try:
            a, c = (float(b[0]), float(b[1]))
        except (TypeError, ValueError, IndexError):
            raise InputError(f"bounds for {path} must be (lower, upper) (got {b!r})") from None
        if not (math.isfinite(a) and math.isfinite(c)):
            raise InputError(f"bounds for {path} must be finite (got {a:g}, {c:g})")
        if a >= c:
            raise InputError(f"bounds for {path}: lower {a:g} must be below upper {c:g}")
        if rule == "pos" and a <= 0:
            raise InputError(f"bounds for {path}: it must be > 0, so the lower bound must be "
                             f"> 0 (got {a:g})")
        if rule == "nonneg" and a < 0:
            raise InputError(f"bounds for {path}: it must be >= 0 (lower bound {a:g})")
        if not a <= v <= c:
            raise InputError(f"{path} = {v:g} (the rig's value, where the fit starts) lies "
                             f"outside its bounds [{a:g}, {c:g}]")
        x0.append(v)
        lo.append(a)
        hi.append(c)
    return names, np.array(x0), np.array(lo), np.array(hi)


# ---------------------------------------------------------------- model response


def _resolvent_rows(A: np.ndarray, b: np.ndarray, C: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``C (sI - A)^-1 b`` at every complex ``s`` (flat), via the complex Schur form of A
    (backward stable, also for the accelerometer filter's double pole)."""
    from scipy.linalg import matrix_balance, schur

    A, (scale, _) = matrix_balance(A, permute=False, separate=True)
    b, C = b / scale, C * scale  # A_bal = S^-1 A S
    T, Z = schur(A, output="complex")
    bt = Z.conj().T @ b
    n = A.shape[0]
    X = np.empty((n, s.size), complex)
    # elementwise products, not BLAS: threaded gemv on these small operands is ~50x slower
    # on a busy machine
    for i in range(n - 1, -1, -1):
        acc = bt[i] + np.einsum("j,jk->k", T[i, i + 1:], X[i + 1:]) if i < n - 1 \
            else np.full(s.size, bt[i])
        X[i] = acc / (s - T[i, i])
    return np.einsum("ij,jk->ik", C @ Z, X)


@dataclass
class _Grid:
    """Where one sensor's model response is needed: lines (rad/s), kernel offsets, weights."""

    w: np.ndarray           # (K,) fitted lines, rad/s
    wg: np.ndarray          # (n_k, K) evaluation points, rad/s
    cw: np.ndarray | None   # (n_k, K) kernel weights per line (None: no kernel)


def _check_names(input: str, outputs: Sequence[str], hint: str = "") -> None:
    """The input and sensors must be the plant's (``hint`` is appended to the message)."""
    if input not in PLANT_INPUTS:
        raise InputError(f"unknown input {input!r}; the model's inputs are "
                         f"{', '.join(PLANT_INPUTS)}{hint}")
    for o in outputs:
        if canonical(o) not in PLANT_OUTPUTS:
            raise InputError(f"sensor {o!r} is not an output of the model; outputs: "
                             f"{', '.join(PLANT_OUTPUTS)}{hint}")


class _PlantResponse:
    """Frequency responses of plant outputs from one input, for parameter vectors."""

    def __init__(self, params, input: str, outputs: Sequence[str], q0, sampling: str,
                 dt: float | None):
        _check_names(input, outputs)
        if input == "Va" and params.servo is None:
            raise InputError("input 'Va' needs a [servo] section in the rig file")
        self.base = build_model(params)
        if input.startswith("base") and not self.base.has_base_motion:
            raise InputError(f"input {input!r} needs formulation 'full'")
        self.i_in = PLANT_INPUTS.index(input)
        outputs = [canonical(o) for o in outputs]  # "tip" -> "tip_displacement"
        self.rows = [PLANT_OUTPUTS.index(o) for o in outputs]
        self.delayed = np.array([o in ("pot", "acc", "gauge") for o in outputs])
        self.q0, self.sampling, self.dt = q0, sampling, dt

    def model(self, params):
        return self.base.with_params(params)

    def __call__(self, params, grids: Sequence[_Grid]) -> list[np.ndarray]:
        """Model response of output k on grid k: (K,) complex, kernel-smoothed."""
        sys = plant(self.model(params), self.q0)
        A, b = np.asarray(sys.A), np.asarray(sys.B)[:, self.i_in]
        C, d = np.asarray(sys.C)[self.rows], np.asarray(sys.D)[self.rows, self.i_in]
        if self.sampling == "zoh":
            A, b = zoh(A, b, self.dt)
        delay = params.sensors.delay
        out = []
        cache: dict[int, np.ndarray] = {}
        for k, g in enumerate(grids):
            key = id(g.wg)
            if key not in cache:
                s = 1j * g.wg.ravel()
                x = np.exp(s * self.dt) if self.sampling == "zoh" else s
                cache[key] = (_resolvent_rows(A, b, C, x) + d[:, None]).reshape(
                    (len(self.rows),) + g.wg.shape)
            G = cache[key][k]
            if delay > 0 and self.delayed[k]:
                G = G * np.exp(-1j * g.wg * delay)
            # einsum, not BLAS (see _resolvent_rows)
            out.append(G[0] if g.cw is None else np.einsum("kl,kl->l", g.cw, G))
        return out


# ---------------------------------------------------------------- the fit


@dataclass(frozen=True)
class PhysicalFit:
    """Fitted physical parameters of a rig.

    Attributes
    ----------
    params : Params
        The rig with the fitted values (a new object; the initial rig is untouched).
    initial : Params
    names : tuple of str
        The freed parameter paths, in order.
    values, x0, std : arrays
        Estimates, initial values and standard deviations (SI units).
    ci : (n, 2) array
        Intervals at ``level``; for parameters searched in log scale (``log_scale``)
        ``exp(log v +- z sd_log)``, so they stay positive.
    cov, corr : (n, n) arrays
        Covariance (SI units, delta method) and correlation matrix.
    sensors : tuple of str
    nrmse, fit_percent : dict sensor -> float
        ``||G - H|| / ||H - mean H||`` over the fitted lines and ``100 (1 - nrmse)``.
    f : dict sensor -> array
        Fitted lines (Hz).
    residuals, response : dict sensor -> complex array
        ``G - H`` and the model's response ``G`` at those lines.
    chi2_reduced : float
        Weighted residual sum of squares per degree of freedom (about 1 when the FRFs'
        stated variances are right and the model fits).
    covariance : str
        'jackknife' or 'sandwich'; ``dof`` is the degrees of freedom of the intervals
        (groups - 1 for the jackknife, inf for the sandwich).
    warnings : tuple of str
        Strongly correlated pairs, parameters the data do not see, estimates at a bound,
        no convergence (each also issued as a ``RuntimeWarning``).
    """

    params: object
    initial: object
    names: tuple[str, ...]
    values: np.ndarray
    x0: np.ndarray
    std: np.ndarray
    ci: np.ndarray
    cov: np.ndarray
    corr: np.ndarray
    log_scale: tuple[bool, ...]
    level: float
    sensors: tuple[str, ...]
    nrmse: dict
    fit_percent: dict
    f: dict
    residuals: dict
    response: dict
    chi2_reduced: float
    converged: bool
    nfev: int
    sampling: str
    covariance: str = "sandwich"
    dof: float = math.inf
    warnings: tuple[str, ...] = ()
    info: dict = field(default_factory=dict, compare=False)

    @property
    def estimates(self) -> dict[str, float]:
        return dict(zip(self.names, self.values.tolist()))

    def to_dict(self) -> dict:
        """JSON-ready summary (NaN/inf as None)."""
        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None

        return {"parameters": {n: {"initial": num(a), "value": num(v), "std": num(s),
                                   "ci": [num(lo), num(hi)], "log_scale": bool(lg)}
                               for n, a, v, s, (lo, hi), lg in
                               zip(self.names, self.x0, self.values, self.std, self.ci,
                                   self.log_scale)},
                "level": self.level,
                "correlation": [[num(c) for c in row] for row in self.corr],
                "sensors": {s: {"nrmse": num(self.nrmse[s]),
                                "fit_percent": num(self.fit_percent[s]),
                                "n_lines": int(self.f[s].size)} for s in self.sensors},
                "chi2_reduced": num(self.chi2_reduced), "converged": self.converged,
                "nfev": self.nfev, "sampling": self.sampling, "covariance": self.covariance,
                "dof": num(self.dof),
                "warnings": list(self.warnings)}


def _frf_rows(frfs) -> list[tuple[str, FRF, int]]:
    """(sensor, FRF, row) for every FRF output to fit."""
    if isinstance(frfs, FRF):
        return [(n, frfs, i) for i, n in enumerate(frfs.output_names)]
    if not isinstance(frfs, Mapping):
        raise InputError("frfs must be an FRF or a mapping sensor name -> FRF")
    out = []
    for sensor, frf in frfs.items():
        if not isinstance(frf, FRF):
            raise InputError(f"frfs[{sensor!r}] must be an FRF (from estimate_frf), got "
                             f"{type(frf).__name__}")
        if sensor in frf.output_names:
            out.append((sensor, frf, frf.output_names.index(sensor)))
        elif frf.n_outputs == 1:
            out.append((sensor, frf, 0))
        else:
            raise InputError(f"frfs[{sensor!r}] has outputs {', '.join(frf.output_names)}; "
                             f"name the one to fit or select it (frf.select(outputs=...))")
    if not out:
        raise InputError("give at least one FRF")
    return out


def _sigma(frf: FRF, row: int, keep: np.ndarray, weighting: str, smooth: int):
    """(sigma per line, raw variance or None, honest) of one FRF output."""
    if weighting not in ("auto", "variance", "coherence", "none"):
        raise InputError(f"weighting must be 'auto', 'variance', 'coherence' or 'none' "
                         f"(got {weighting!r})")
    sig, raw = fit_weights(frf, row, weighting, keep, smooth)
    if raw is not None and frf.method == "welch" and smooth > 5:
        # the wide running median flattens the variance peaks of lightly damped modes
        # (leakage errors grow with |H|: 10^3 x the median there); a 5-line median keeps
        # them, so the peak lines are not over-weighted (damping spread 3 % -> 0.25 % on
        # the unitau study), and is still not the line's own estimate
        from scipy.ndimage import median_filter

        sig = np.maximum(sig, np.sqrt(median_filter(raw, size=5, mode="nearest")))
    if raw is not None and np.all(raw == 1.0) and weighting == "auto":
        raw = None  # 'auto' on an FRF without variances: unit weights
    if weighting == "coherence":
        sig = sig / math.sqrt(max(frf.n_averages, 1.0))
    if weighting == "none" or (weighting == "auto" and raw is None):
        sig = sig * (np.median(np.abs(frf.H[row, keep])) or 1.0)
        return sig, None, False
    return sig, raw, True


@dataclass
class _SensorData:
    grid: _Grid
    H: np.ndarray
    sig: np.ndarray
    raw: np.ndarray | None
    rho: tuple[float, ...]
    keep: np.ndarray
    honest: bool


def _sensor_data(sensor, frf, row, fmin_hz, fmax_hz, sampling, weighting, smooth, leakage,
                 shared) -> _SensorData:
    """The lines of one sensor to fit, their weights and the model's evaluation grid."""
    keep = np.isfinite(frf.H[row]) & (frf.f > 0)
    if fmin_hz is not None:
        keep &= frf.f >= fmin_hz
    if fmax_hz is not None:
        keep &= frf.f <= fmax_hz
    if sampling == "zoh":
        keep &= frf.f < frf.fs / 2
    if not keep.any():
        raise InputError(f"{sensor}: no frequency lines to fit between {fmin_hz} and {fmax_hz} Hz")
    sig, raw, honest = _sigma(frf, row, keep, weighting, smooth)
    em = frf.error_model
    win = em.window if isinstance(em, WelchErrorModel) else None
    if leakage is True and win is None:
        raise InputError(f"leakage=True needs Welch FRFs that record their window "
                         f"({sensor}'s does not)")
    key = (id(frf), keep.tobytes())
    if key not in shared:
        w = frf.w[keep]
        if win is not None and leakage in (True, "auto"):
            off, cw = window_kernel(np.asarray(win), frf.fs)
            wg = w[None, :] + 2 * np.pi * off[:, None]
            # the kernel of the lowest lines reaches f = 0, where a free joint's integrator
            # has its pole: those points are dropped (weights renormalized per line)
            away = np.abs(wg) > 1e-9 * w[-1]
            cw = np.where(away, cw[:, None], 0.0)
            wg = np.where(away, wg, w[None, :])  # any finite point; weight 0
            shared[key] = _Grid(w, wg, cw / cw.sum(axis=0))
        else:
            shared[key] = _Grid(w, w[None, :], None)
    return _SensorData(shared[key], frf.H[row, keep], sig, raw, frf.line_correlation, keep,
                       honest)


def _messages(names, corr, null, insensitive, corr_warn) -> list[str]:
    """Identifiability warnings: no influence, strongly correlated pairs, null directions."""
    msgs = [f"{names[j]} does not affect the fitted responses: it is not identifiable from "
            f"these FRFs" for j in np.flatnonzero(insensitive)]
    pairs = [m + (" (or free beam.EI)" if "beam.E and beam.I" in m else "")
             for m in strong_correlations(corr, names, corr_warn)]
    msgs += pairs
    for v in null:  # combinations of more parameters than the pairs above
        who = [names[j] for j in np.flatnonzero(np.abs(v) > 0.2)]
        if len(who) > 2 or not any(who[0] in m and who[-1] in m for m in pairs):
            msgs.append(f"only a combination of {', '.join(who)} is determined by these FRFs"
                        f" (near-null direction of the Jacobian); fix all but one of them")
    return msgs


def _jackknife_steps(J, rows, data, G):
    """Linearized delete-a-group estimates (one Gauss-Newton step from the fit, in the
    search variables) over the Welch segment groups every FRF keeps; None without them."""
    R = None
    for (_, frf, row), dat, g in zip(rows, data, G):
        keep, sd = dat.keep, dat.sig
        em = frf.error_model
        groups = em.groups if isinstance(em, WelchErrorModel) else None
        if groups is None or len(groups.counts) < 4:
            return None
        gf = groups.f
        idx = np.clip(np.searchsorted(gf, frf.f[keep]), 0, gf.size - 1)
        gxx, gyy, gxy = (groups.Gxx[:, idx], groups.Gyy[:, row, idx],
                         groups.Gxy[:, row, idx])
        txx, tyy, txy = gxx.sum(0), gyy.sum(0), gxy.sum(0)
        e = []
        for k in range(gxx.shape[0]):
            Hk = spectra_estimate(txx - gxx[k], tyy - gyy[k], txy - gxy[k], groups.estimator)[0]
            ek = (g - Hk) / sd * math.sqrt(2)
            e.append(np.concatenate([ek.real, ek.imag]))
        e = np.array(e)
        if R is not None and R.shape[0] != e.shape[0]:
            return None
        R = e if R is None else np.hstack([R, e])
    P = conditioned_covariance(J)[0]
    return -(P @ J.T @ R.T).T


def fit_physical(params, frfs, free, *, input: str = "Va", q0=None,
                 fmin_hz: float | None = None, fmax_hz: float | None = None,
                 weighting: str = "auto", sampling: str = "continuous",
                 leakage: bool | str = "auto", level: float = 0.90,
                 covariance: str = "auto", absolute_sigma: bool = False,
                 sigma_smooth: int = 31,
                 corr_warn: float = 0.999, max_nfev: int | None = None,
                 **deprecated) -> PhysicalFit:
    """Fit physical parameters of ``params`` jointly to measured FRFs of several sensors.

    Parameters
    ----------
    params : Params
        The rig; its values are the starting point and everything not freed stays fixed.
    frfs : mapping sensor -> FRF, or one FRF
        Measured responses from ``input``; a sensor name is a plant output (``pot``,
        ``acc``, ``gauge``, ``strain``, ``tip``, ...; see :func:`fsms.linear.plant`).  A
        multi-output FRF in the mapping contributes its output of that name; a single FRF
        contributes every output, named by its ``output_names``.
    free : mapping path -> (lower, upper) or None, or a sequence of paths
        Dotted paths into the rig file (see :func:`parameter_paths`); ``None`` bounds are a
        decade either side of the rig's value.
    input : str
        Plant input the FRFs were measured from: ``Va`` (V), ``torque``, ``base_radial``,
        ``base_slew``.
    q0 : joint angles (rad) to linearize about (default 0).
    fmin_hz, fmax_hz : float, optional
        Lines to fit (Hz).
    weighting : {'auto', 'variance', 'coherence', 'none'}
        Line standard deviations: the FRFs' variances (running median over lines for Welch
        estimates; 'auto' falls back to 'none' without them), from coherence and averages,
        or the median ``|H|`` of each sensor.
    sampling : {'continuous', 'zoh'}
        Compare with ``G(i w)``, or with the zero-order-hold discretization at the FRFs'
        ``fs`` (``H(e^{i w dt})``: held input, outputs sampled at the same instants).
    leakage : 'auto' or bool
        Smooth the model by the Welch window's spectral kernel before comparing (the
        expected value of H1 for broadband input); 'auto' for FRFs that record a window.
    level : float
        Confidence level of the intervals.
    covariance : {'auto', 'jackknife', 'sandwich'}
        'jackknife': delete-a-group jackknife over the Welch segment groups every FRF keeps
        (all FRFs need the same number of groups, >= 4; the errors of leakage-dominated
        resonance lines are captured); 'sandwich': from the line variances and the
        window's line correlation.  'auto': jackknife when possible.
    absolute_sigma : bool
        Sandwich only: take the weights as the true standard deviations (no ``chi2``
        scaling).
    corr_warn : float
        Warn about parameter pairs whose estimates correlate beyond this.

    Returns
    -------
    PhysicalFit

    Raises
    ------
    ValueError
        Unknown parameter path (the message lists the valid ones), bad bounds, a sensor or
        input the model does not have.

    Warns
    -----
    RuntimeWarning
        Strongly correlated (not separately identifiable) parameters, parameters without
        influence on the fitted responses, estimates at a bound, no convergence.
    """
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "fit_physical")
    from scipy.optimize import least_squares
    from scipy.stats import norm
    from scipy.stats import t as student_t


    if covariance not in ("auto", "jackknife", "sandwich"):
        raise InputError(f"covariance must be 'auto', 'jackknife' or 'sandwich' "
                         f"(got {covariance!r})")
    if sampling not in SAMPLING:
        raise InputError(f"sampling must be one of {', '.join(SAMPLING)} (got {sampling!r})")
    if not 0 < level < 1:
        raise InputError(f"level must be between 0 and 1 (got {level})")
    if fmin_hz is not None and fmax_hz is not None and fmin_hz >= fmax_hz:
        raise InputError(f"fmin_hz must be below fmax_hz (got {fmin_hz} >= {fmax_hz} Hz)")
    rows = _frf_rows(frfs)
    names, x0, lo, hi = _bounds(params, free)
    sensors = tuple(r[0] for r in rows)
    if len(set(sensors)) != len(sensors):
        raise InputError(f"sensor given twice: {', '.join(sensors)}")
    dt = None
    if sampling == "zoh":
        rates = {r[1].fs for r in rows}
        if len(rates) != 1:
            raise InputError("sampling='zoh' needs FRFs at one sampling rate")
        dt = 1.0 / rates.pop()
    resp = _PlantResponse(params, input, sensors, q0, sampling, dt)

    shared: dict = {}  # sensors of one FRF share their evaluation grid
    data = [_sensor_data(sensor, frf, row, fmin_hz, fmax_hz, sampling, weighting, sigma_smooth,
                         leakage, shared) for sensor, frf, row in rows]
    grids, Hs, sigs = [d.grid for d in data], [d.H for d in data], [d.sig for d in data]
    honest = all(d.honest for d in data)
    n_lines = sum(h.size for h in Hs)
    if 2 * n_lines <= len(names):
        raise InputError(f"{n_lines} frequency lines: too few for {len(names)} parameters")

    sp = SearchSpace(x0, lo, hi)
    logp, to_theta, qlo, qhi = sp.logp, sp.theta, sp.qlo, sp.qhi
    state = {"nfev": 0}

    def rig(q):
        try:
            return _with_values(params, dict(zip(names, to_theta(q))))
        except ParamsError as exc:
            raise InputError(f"the bounds allow an invalid rig ({exc}); tighten them") \
                from None

    def responses(q):
        state["nfev"] += 1
        return resp(rig(q), grids)

    def resid(q):
        G = responses(q)
        parts = []
        for g, h, sd in zip(G, Hs, sigs):
            e = (g - h) / sd * math.sqrt(2)
            parts += [e.real, e.imag]
        return np.concatenate(parts)

    sol = least_squares(resid, sp.q0, bounds=(qlo, qhi), x_scale="jac", method="trf",
                        jac="2-point", diff_step=1e-5,
                        max_nfev=max_nfev or 50 * (len(names) + 1),
                        ftol=1e-12, xtol=1e-10, gtol=1e-10)
    q = sol.x
    msgs: list[str] = []
    converged = bool(sol.status > 0)
    if not converged:
        msgs.append(f"did not converge in {sol.nfev} evaluations ({sol.message})")
    # central-difference Jacobian at the optimum for the covariance
    h = 1e-5
    J = np.empty((sol.fun.size, q.size))
    for j in range(q.size):
        dq = np.zeros(q.size)
        dq[j] = h
        J[:, j] = (resid(np.minimum(q + dq, qhi)) - resid(np.maximum(q - dq, qlo))) / (
            min(q[j] + h, qhi[j]) - max(q[j] - h, qlo[j]))
    G = responses(q)
    # sandwich with the per-line variances and the line correlation, block per sensor
    mid = np.zeros((q.size, q.size))
    chi2_num = 0.0
    pos = 0

    for g, dat in zip(G, data):
        hh, sd, raw, K = dat.H, dat.sig, dat.raw, dat.H.size
        Jb = np.vstack([J[pos:pos + K], J[pos + K:pos + 2 * K]])
        pos += 2 * K
        v = None if raw is None else raw / sd**2
        mid += sandwich(Jb, dat.rho, K, v)
        chi2_num += float(np.sum(np.abs(g - hh) ** 2 / (sd**2 if raw is None else raw)))
    chi2 = chi2_num / max(1.0, n_lines - q.size / 2)
    cond = conditioned_covariance(J, mid)
    cov_q, insensitive, null = cond.cov, cond.insensitive, cond.null
    scale = 1.0 if absolute_sigma else (max(1.0, chi2) if honest else chi2)
    cov_q = cov_q * scale
    jk = None if covariance == "sandwich" else _jackknife_steps(J, rows, data, G)
    if covariance == "jackknife" and jk is None:
        raise InputError("covariance='jackknife' needs Welch FRFs with >= 4 segment groups "
                         "(from estimate_frf)")
    dof = math.inf
    if jk is not None:
        d = jk - jk.mean(axis=0)
        cov_q = (jk.shape[0] - 1) / jk.shape[0] * d.T @ d
        dof = jk.shape[0] - 1
    theta = to_theta(q)
    D = sp.dtheta(q)
    cov = cov_q * np.outer(D, D)
    sd_q = np.sqrt(np.clip(np.diag(cov_q), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_q / np.outer(sd_q, sd_q)
    # unresolved directions: no interval, wherever along them the optimiser stopped
    sd_q[insensitive | cond.unbounded] = np.inf
    std = sd_q * D
    z = float(norm.ppf(0.5 + level / 2) if not math.isfinite(dof) else
              student_t.ppf(0.5 + level / 2, dof))
    with np.errstate(over="ignore", invalid="ignore"):  # unidentified: (0, inf)
        ci = np.column_stack([np.where(logp, theta * np.exp(-z * sd_q), theta - z * std),
                              np.where(logp, theta * np.exp(z * sd_q), theta + z * std)])
    corr[insensitive, :] = np.nan
    corr[:, insensitive] = np.nan
    np.fill_diagonal(corr, 1.0)
    msgs += _messages(names, corr, null, insensitive, corr_warn)
    span = qhi - qlo
    for j in range(q.size):
        if insensitive[j]:
            q[j] = sp.q0[j]  # not moved by the data: keep the rig's value
            theta[j] = x0[j]
        elif np.isfinite(span[j]) and min(q[j] - qlo[j], qhi[j] - q[j]) <= 1e-6 * span[j]:
            msgs.append(f"{names[j]} = {theta[j]:.6g} is at its bound: widen the bounds; "
                        f"its interval is not reliable")
    for m in msgs:
        warnings.warn(f"fit_physical: {m}", RuntimeWarning, stacklevel=2)
    fitted = rig(q)
    res, nrmse, fitp, fdict, gdict = {}, {}, {}, {}, {}
    for (sensor, _, _), g, hh, grid in zip(rows, G, Hs, grids):
        e = g - hh
        nr = float(np.linalg.norm(e) / np.linalg.norm(hh - hh.mean()))
        res[sensor], gdict[sensor], fdict[sensor] = e, g, grid.w / (2 * np.pi)
        nrmse[sensor], fitp[sensor] = nr, 100 * (1 - nr)
    return PhysicalFit(fitted, params, tuple(names), theta, x0, std, ci, cov, corr,
                       tuple(bool(b) for b in logp), level, sensors, nrmse, fitp, fdict,
                       res, gdict, float(chi2), converged, state["nfev"], sampling,
                       "sandwich" if jk is None else "jackknife", float(dof), tuple(msgs),
                       {"cost": float(sol.cost), "status": int(sol.status)})


# ---------------------------------------------------------------- workflow (CLI)


def greybox_file(data, params, input: str, outputs: Sequence[str], free, *,
                 fs: float | None = None, nperseg: int | None = None,
                 periodic: bool = False, fmin_hz: float | None = None,
                 fmax_hz: float | None = None, sampling: str = "zoh", out=None,
                 columns=None, gain_unit: str | None = None, phase_unit: str | None = None,
                 **deprecated) -> dict:
    """Welch (or whole-period) FRFs of ``outputs`` against ``input`` from a data file ->
    :func:`fit_physical`; JSON-ready dict.  Without ``fmin_hz`` / ``fmax_hz`` the band is the
    input's excited lines (input spectrum within 20 dB of its 90th percentile).  Channels
    are named as the plant's input and outputs, or mapped ``COLUMN=NAME``; ``free`` takes
    ``PATH`` or ``PATH=LO:HI`` strings (or a mapping); ``out`` writes the fitted rig as
    TOML.  ``data`` may be an FRF file (fsms HDF5, UFF 58 type 4, text f + gain/phase or
    re/im): it is fitted as it is (no FRF estimation; its outputs named by ``outputs``)."""
    fmin_hz, fmax_hz = renamed_band(deprecated, fmin_hz, fmax_hz, "greybox_file")
    rig = load_params(params) if isinstance(params, str) else params

    def split(item: str) -> tuple[str, str]:
        col, _, name = item.partition("=")
        return col.strip(), (name or col).strip()

    in_col, in_name = split(input)
    cols, sensors = zip(*(split(o) for o in outputs)) if outputs else ((), ())
    _check_names(in_name, sensors, " (map a data column with COLUMN=NAME)")
    free = free if isinstance(free, Mapping) else parse_free(free)
    _bounds(rig, free)  # bad paths and bounds fail before the data are read
    src = read_measurement(data, fs, columns=columns, gain_unit=gain_unit,
                           phase_unit=phase_unit)
    if isinstance(src, FRF):  # an FRF file: fitted as it is, no FRF estimation
        if nperseg is not None or periodic:
            raise InputError(f"{'--nperseg' if nperseg is not None else '--periodic'}: "
                             f"{Path(data).name} holds an FRF ({src.method}), not a time "
                             "record: there is nothing to estimate")
        frf = frf_channels(src, in_col, list(cols), Path(data).name)
        if sampling == "zoh" and not math.isfinite(frf.fs):
            raise InputError(f"{Path(data).name}: --sampling zoh needs the sampling rate, "
                             "which this FRF file does not store: give --fs HZ (or "
                             "--sampling continuous)")
    else:
        frf = frf_from_record(src, in_col, list(cols), nperseg=nperseg, periodic=periodic)
    frf = replace(frf, output_names=tuple(sensors))
    if fmin_hz is None or fmax_hz is None:
        # default band: the lines the input excites (within 20 dB of its level, the 90th
        # percentile); outside it a measured FRF is output noise over almost no input,
        # which a physical model, right or wrong, cannot fit
        g = frf.Gxx if frf.Gxx is not None else np.ones(frf.f.size)
        band = frf.f[excited(g, 1e-2) & (frf.f > 0)]
        if band.size:
            fmin_hz = float(band[0]) if fmin_hz is None else fmin_hz
            fmax_hz = float(band[-1]) if fmax_hz is None else fmax_hz
    with warnings.catch_warnings():  # they are in the result's warnings
        warnings.simplefilter("ignore", RuntimeWarning)
        res = fit_physical(rig, frf, free, input=in_name, fmin_hz=fmin_hz, fmax_hz=fmax_hz,
                           sampling=sampling)
    if out is not None:
        try:
            with open(out, "w", encoding="utf-8") as fh:
                fh.write(to_toml(res.params))
        except OSError as exc:
            raise InputError(f"cannot write {out}: {exc}") from None
    d = res.to_dict()
    d.update({"rig": rig.name, "input": in_name,
              "fs": frf.fs if math.isfinite(frf.fs) else None, "band_hz": [fmin_hz, fmax_hz],
              "out": None if out is None else str(out),
              "notes": list(error_model_notes(frf)),
              "n_lines": sum(int(res.f[s].size) for s in res.sensors)})
    return d
