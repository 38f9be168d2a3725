"""simulate(): integrate the nonlinear equations of motion of an FSMS.

``M(q) qdd + h(q, qd) + D qd + K q = B u + f_base(q, qd, base)`` with each micro joint

- ``free``: no torque;
- ``torque``: torque input u(t) (a :class:`Signal`, a CSV file, or a Python callable);
- ``locked``: held at its angle (its rows and columns drop out; the locking torque is
  reported in ``u``);
- ``prescribed``: angle, rate and acceleration given (a stiff velocity servo), as in
  eq. 10; the flexible rows are solved with the joint acceleration known and the torque
  the actuator needed is reported in ``u``.  The motion is a :class:`Signal` added to the
  joint's initial angle, a callable ``fn(t) -> (s, s', s'')``, or state feedback
  :class:`AccelerationLaw` ``fn(t, x) -> qdd_r`` (the paper's eq. 19).

Methods: ``adaptive`` (= ``dop853``, 8th order with error control), ``rk45`` and
``stiff`` (ROS34PW2, a linearly implicit, L-stable Rosenbrock-W method for models with
many or strongly damped beam modes) run in compiled loops; ``rk4`` is fixed-step with the
torque held over each step (zero-order hold, what a sampled controller's D/A output does);
``radau``, ``bdf`` and ``lsoda`` use scipy's implicit integrators with the compiled
right-hand side and Jacobian.  Inputs given as Python callables go through scipy (``stiff``
then means Radau) or a Python RK4 loop; they are correct, only slower.
"""

from __future__ import annotations

import functools
import inspect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from .._deprecation import warn_renamed
from .._version import __version__
from ..errors import InputError
from ..jit import backend as jit
from ..jit.integrate import dense_root
from ..lti.linearization import check_q0 as _q0  # one place validates a configuration
from ..lti.linearization import modes as linear_modes
from ..model.compile import NumericModel
from ..params import to_dict
from . import _backend as be
from .files import read_signal_csv
from .joints import JOINT_CONDITIONS, normalize_joints
from .result import SimulationResult
from .scenarios import BaseMotion, modal_damping
from .signals import Signal, constant

__all__ = ["JOINT_CONDITIONS", "METHODS", "AccelerationLaw", "MotionFunction", "rhs_function",
           "simulate"]



def __getattr__(name: str):
    if name == "JOINT_MODES":  # deprecated name of JOINT_CONDITIONS
        warn_renamed("fsms.simulate.JOINT_MODES", "fsms.simulate.JOINT_CONDITIONS")
        return JOINT_CONDITIONS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


METHODS = ("adaptive", "dop853", "rk45", "rk4", "stiff", "radau", "bdf", "lsoda")
_IMPLICIT = {"radau": "Radau", "bdf": "BDF", "lsoda": "LSODA"}
_MODE_CODE = {"free": be.J_TORQUE, "torque": be.J_TORQUE, "locked": be.J_LOCKED,
              "prescribed": be.J_PRESCRIBED}
_STATUS = {0: "ok", 1: "event", -1: "small step", -2: "max steps", -3: "non-finite",
           -4: "singular"}
# the largest result a run may allocate (refused before allocating, exit 2 on the CLI)
MEMORY_BUDGET = 4 * 2**30
RK4_STABILITY = 2.5  # substeps='auto' keeps omega_max * h below this (RK4's limit: 2.83)


@dataclass(frozen=True)
class AccelerationLaw:
    """Prescribed joint accelerations as state feedback: ``fn(t, x)`` returns the
    acceleration (rad/s^2) of each prescribed joint, in joint order (a number for one).

    The paper's eq. 19 is such a law: ``qdd_r = M_fr^-1 (G_f qd_f - N_fr qd_r)``.
    """

    fn: Callable[[float, np.ndarray], Any]
    label: str = ""


@dataclass(frozen=True)
class MotionFunction:
    """Prescribed joint motion as a Python function of time: ``fn(t)`` returns
    (s, s', s'') -- displacement from the initial angle (rad), rate, acceleration -- of
    each prescribed joint (numbers for one joint)."""

    fn: Callable[[float], Any]
    label: str = ""


def _n_params(fn) -> int:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return 2
    ps = [p for p in sig.parameters.values()
          if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
    if any(p.kind == p.VAR_POSITIONAL for p in sig.parameters.values()):
        return 2
    return len(ps)


def _as_signal(value, what: str) -> Signal | None:
    if value is None:
        return None
    if isinstance(value, Signal):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return constant(value)
    raise InputError(f"{what} must be a Signal or a number (got {type(value).__name__})")


def _per_joint(value, nl: int, what: str) -> list:
    """Spread an input over the joints: one item for 1 joint, else a sequence of nl."""
    if isinstance(value, (Signal, int, float)) and not isinstance(value, bool):
        if nl != 1:
            raise InputError(f"{what}: give one entry per joint ({nl} joints), e.g. a list "
                             "with None for joints without input")
        return [value]
    if isinstance(value, Sequence) and not isinstance(value, str):
        items = list(value)
        if len(items) != nl:
            raise InputError(f"{what} has the wrong length; expected {nl} (one per joint), "
                             f"got {len(items)}")
        return items
    raise InputError(f"{what} must be a Signal, a number, a sequence per joint, a CSV path "
                     f"or a callable (got {type(value).__name__})")


@dataclass
class _Inputs:
    modes: list[str]
    codes: np.ndarray
    terms: list[tuple[int, int, tuple]]
    torque_fn: Callable | None = None
    accel_fn: Callable | None = None
    motion_fn: Callable | None = None
    signals: dict[str, Signal] | None = None
    described: dict[str, Any] | None = None

    @property
    def python(self) -> bool:
        return any(f is not None for f in (self.torque_fn, self.accel_fn, self.motion_fn))


def _signals_per_joint(value, nl: int, arg: str, what: str) -> tuple[list, list[bool]]:
    """One Signal (or None) per joint from argument ``arg``, and which joints have one."""
    sigs = [_as_signal(item, f"{what} of joint {j + 1}")
            for j, item in enumerate(_per_joint(value, nl, arg))]
    return sigs, [s is not None for s in sigs]


def _inputs(model: NumericModel, joints, torque, prescribed, base) -> _Inputs:
    nl = model.n_links
    given_t = [False] * nl
    given_p = [False] * nl
    torque_sig: list[Signal | None] = [None] * nl
    presc_sig: list[Signal | None] = [None] * nl
    torque_fn = accel_fn = motion_fn = None
    described: dict[str, Any] = {}

    if torque is not None:
        if isinstance(torque, (str, Path)):
            names, sigs = read_signal_csv(torque, interp="zoh")
            described["torque_csv"] = str(torque)
            if joints is None or isinstance(joints, str):
                tj = list(range(nl))
            else:
                tj = [j for j, m in enumerate(normalize_joints(model, joints)) if m == "torque"]
            if len(sigs) != len(tj):
                raise InputError(f"{torque}: {len(sigs)} torque columns ({', '.join(names)}), "
                                 f"expected {len(tj)} (one per torque joint)")
            for j, sg in zip(tj, sigs):
                torque_sig[j] = sg
                given_t[j] = True
        elif callable(torque) and not isinstance(torque, Signal):
            torque_fn = torque
            given_t = [True] * nl
            described["torque"] = f"callable {getattr(torque, '__name__', repr(torque))}"
        else:
            torque_sig, given_t = _signals_per_joint(torque, nl, "torque", "torque")

    if prescribed is not None:
        if isinstance(prescribed, AccelerationLaw):
            accel_fn = prescribed.fn
            described["prescribed"] = f"acceleration law {prescribed.label or ''}".strip()
            given_p = [True] * nl
        elif isinstance(prescribed, MotionFunction) or (callable(prescribed)
                                                        and not isinstance(prescribed, Signal)):
            motion_fn = prescribed.fn if isinstance(prescribed, MotionFunction) else prescribed
            described["prescribed"] = "motion function"
            given_p = [True] * nl
        else:
            presc_sig, given_p = _signals_per_joint(prescribed, nl, "prescribed",
                                                      "prescribed motion")

    if joints is None:
        modes = ["prescribed" if given_p[j] else "torque" if given_t[j] else "free"
                 for j in range(nl)]
    else:
        modes = normalize_joints(model, joints)
    for j, m in enumerate(modes):
        if given_t[j] and torque_fn is None and m != "torque":
            raise InputError(f"joint {j + 1} is {m!r}; a torque input needs the joint "
                             "condition 'torque'")
        if m == "prescribed" and not given_p[j]:
            raise InputError(f"joint {j + 1} is 'prescribed' but no motion is given "
                             "(prescribed=...)")
        if given_p[j] and presc_sig[j] is not None and m != "prescribed":
            raise InputError(f"joint {j + 1} is {m!r}; a prescribed motion needs the joint "
                             "mode 'prescribed'")
    if (accel_fn is not None or motion_fn is not None) and "prescribed" not in modes:
        raise InputError("a prescribed-motion law is given but no joint is 'prescribed'")
    if torque_fn is not None and "torque" not in modes:
        raise InputError("a torque function is given but no joint is 'torque'")

    codes = np.array([_MODE_CODE[m] for m in modes], dtype=np.int64)
    for j, m in enumerate(modes):
        if m == "torque" and torque_fn is not None:
            codes[j] = be.J_TORQUE_EXT
        if m == "prescribed" and (accel_fn is not None or motion_fn is not None):
            codes[j] = be.J_ACCEL

    terms: list[tuple[int, int, tuple]] = []
    signals: dict[str, Signal] = {}
    for j in range(nl):
        if modes[j] == "torque" and torque_sig[j] is not None:
            signals[f"torque_{j + 1}"] = torque_sig[j]
            terms += [(j, k, d) for k, d in torque_sig[j].terms]
        if modes[j] == "prescribed" and presc_sig[j] is not None:
            signals[f"prescribed_{j + 1}"] = presc_sig[j]
            terms += [(nl + j, k, d) for k, d in presc_sig[j].terms]
    if base is not None:
        if not isinstance(base, BaseMotion):
            raise InputError(f"base must be a BaseMotion (got {type(base).__name__})")
        if base.moving and not model.has_base_motion:
            raise InputError(f"formulation {model.spec.formulation!r} has no base-motion terms;"
                             " macro motion needs formulation 'full'")
        if base.radial is not None:
            signals["base_radial"] = base.radial
            terms += [(2 * nl, k, d) for k, d in base.radial.terms]
        if base.slew is not None:
            signals["base_slew"] = base.slew
            terms += [(2 * nl + 1, k, d) for k, d in base.slew.terms]
    described.update({k: s.describe() for k, s in signals.items()})
    return _Inputs(modes, codes, terms, torque_fn, accel_fn, motion_fn, signals, described)


def _call_vec(fn, t: float, x: np.ndarray, n: int, what: str, nargs: int) -> np.ndarray:
    v = fn(t, x) if nargs >= 2 else fn(t)
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    if a.size != n:
        raise InputError(f"{what} returned {a.size} values, expected {n}")
    return a


class _Callables:
    """Python callables of the inputs, evaluated into the arrays the kernels read."""

    def __init__(self, inp: _Inputs, nl: int):
        self.inp = inp
        self.nl = nl
        self.tj = [j for j, m in enumerate(inp.modes) if m == "torque"]
        self.pj = [j for j, m in enumerate(inp.modes) if m == "prescribed"]
        self.t_args = _n_params(inp.torque_fn) if inp.torque_fn is not None else 0
        self.u = np.zeros(nl)
        self.a = np.zeros(nl)

    def torque(self, t: float, x: np.ndarray) -> np.ndarray:
        if self.inp.torque_fn is not None:
            v = _call_vec(self.inp.torque_fn, t, x, len(self.tj), "torque function",
                          self.t_args)
            self.u[self.tj] = v
        return self.u

    def motion(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = self.inp.motion_fn(t)
        try:
            s, s1, s2 = (np.atleast_1d(np.asarray(v, float)).ravel() for v in out)
        except (TypeError, ValueError):
            raise InputError("a prescribed motion function must return (s, s', s'')") from None
        for v in (s, s1, s2):
            if v.size != len(self.pj):
                raise InputError(f"motion function returned {v.size} values per item, "
                                 f"expected {len(self.pj)}")
        return s, s1, s2

    def accel(self, t: float, x: np.ndarray) -> np.ndarray:
        if self.inp.accel_fn is not None:
            self.a[self.pj] = _call_vec(self.inp.accel_fn, t, x, len(self.pj),
                                        "acceleration law", 2)
        elif self.inp.motion_fn is not None:
            self.a[self.pj] = self.motion(t)[2]
        return self.a


# ------------------------------------------------------------------ checks


def _finite_number(name: str, v, *, positive: bool = False, allow_inf: bool = False) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number (got {v!r})") from None
    if math.isnan(f) or (math.isinf(f) and not allow_inf):
        raise InputError(f"{name} must be finite (got {f})")
    if positive and not f > 0:
        raise InputError(f"{name} must be > 0 (got {f:g})")
    return f


def _initial_state(model: NumericModel, x0, q0, qd0) -> np.ndarray:
    n = model.n
    if x0 is not None:
        if q0 is not None or qd0 is not None:
            raise InputError("give either x0 or q0/qd0, not both")
        x = np.atleast_1d(np.asarray(x0, dtype=float)).ravel()
        if x.size != 2 * n:
            raise InputError(f"x0 has the wrong size; expected {2 * n} (q and qd of "
                             f"{', '.join(model.dofs)}), got {x.size}")
    else:
        q = _q0(model, q0)
        if qd0 is None:
            qd = np.zeros(n)
        else:
            qd = np.atleast_1d(np.asarray(qd0, dtype=float)).ravel()
            if qd.size == model.n_links:
                qd = np.concatenate([qd, np.zeros(model.n_modes)])
            if qd.size != n:
                raise InputError(f"qd0 has the wrong size; expected {model.n_links} joint "
                                 f"rates or {n} rates, got {qd.size}")
        x = np.concatenate([q, qd])
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        names = list(model.dofs) + ["qd_" + d[2:] for d in model.dofs]
        i = int(bad[0])
        raise InputError(f"initial state must be finite ({names[i]} = {x[i]})")
    return x


def _damping(model: NumericModel, damping) -> np.ndarray:
    if damping is None:
        return np.array(model.D, dtype=float)
    arr = np.asarray(damping, dtype=float)
    if arr.ndim == 2:
        if arr.shape != (model.n, model.n) or not np.all(np.isfinite(arr)):
            raise InputError(f"damping matrix must be finite, {model.n} x {model.n}")
        return arr
    return modal_damping(model, damping)


def _limits(model: NumericModel, limits, on_limit: str, x: np.ndarray,
            modes: list[str]) -> tuple[np.ndarray, np.ndarray]:
    nl = model.n_links
    lim = np.tile(np.array([-np.inf, np.inf]), (nl, 1))
    act = np.zeros(nl, dtype=np.int64)
    if limits is None:
        return lim, act
    if on_limit not in ("stop", "lock"):
        raise InputError(f"on_limit must be 'stop' or 'lock' (got {on_limit!r})")
    items = list(limits)
    if nl == 1 and len(items) == 2 and all(isinstance(v, (int, float)) for v in items):
        items = [tuple(items)]
    if len(items) != nl:
        raise InputError(f"limits has the wrong length; expected {nl} (lo, hi) pairs "
                         "or None per joint")
    for j, item in enumerate(items):
        if item is None:
            continue
        try:
            lo, hi = (float(v) for v in item)
        except (TypeError, ValueError):
            raise InputError(f"limits of joint {j + 1} must be (lo, hi) in rad") from None
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            raise InputError(f"limits of joint {j + 1} need lo < hi (got {lo:g}, {hi:g})")
        if not lo < x[j] < hi:
            raise InputError(f"joint {j + 1} starts at {x[j]:g} rad, outside its limits "
                             f"({lo:g}, {hi:g})")
        if modes[j] in ("locked", "prescribed"):
            continue
        lim[j] = lo, hi
        act[j] = be.LIM_STOP if on_limit == "stop" else be.LIM_LOCK
    return lim, act


def _auto_substeps(model: NumericModel, q: np.ndarray, modes: list[str], dt: float) -> int:
    w = 0.0
    conds = ["locked"] if all(m in ("locked", "prescribed") for m in modes) else ["free",
                                                                                   "locked"]
    for cond in conds:
        try:
            om = linear_modes(model, q[:model.n], cond).omega
        except (ValueError, np.linalg.LinAlgError):
            continue
        if om.size:
            w = max(w, float(np.max(om)))
    return max(1, math.ceil(w * dt / RK4_STABILITY))


# ------------------------------------------------------------------ progress


class _Progress:
    """Reports a fraction done; shows a rich bar once a run has taken more than 1 s."""

    def __init__(self, progress, label: str):
        self.fn = progress if callable(progress) else None
        self.rich = progress is True
        self.label = label
        self.t0 = time.perf_counter()
        self.bar = None
        self.task = None

    def update(self, frac: float) -> None:
        if self.fn is not None:
            self.fn(frac)
        if self.rich and self.bar is None and time.perf_counter() - self.t0 > 1.0:
            from rich.console import Console
            from rich.progress import Progress

            console = Console(stderr=True)
            self.rich = console.is_terminal  # off a terminal a transient bar leaves a blank line
            if self.rich:
                self.bar = Progress(console=console, transient=True)
                self.bar.start()
                self.task = self.bar.add_task(self.label, total=1.0)
        if self.bar is not None:
            self.bar.update(self.task, completed=frac)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _chunks(n_samples: int, enabled: bool) -> list[tuple[int, int]]:
    """Sample index ranges [k0, k1] (inclusive ends) covering 0..n-1."""
    if not enabled or n_samples < 200:
        return [(0, n_samples - 1)]
    edges = np.unique(np.linspace(0, n_samples - 1, 101).round().astype(int))
    return list(zip(edges[:-1], edges[1:]))


# ------------------------------------------------------------------ runners


@dataclass
class _Run:
    X: np.ndarray
    k: int  # samples filled
    status: int
    t_stop: float
    steps: int = 0
    rejected: int = 0
    nfev: int = 0
    events: list | None = None  # (t, joint, limit value)
    U: np.ndarray | None = None
    A: np.ndarray | None = None
    S: np.ndarray | None = None  # motion functions: s, s' of prescribed joints


def _events_from(ev_t, ev_j, n_ev) -> list:
    """(t, joint, side) of the events a kernel recorded (ev_j = 2 joint + side, side 1 at
    the upper limit)."""
    return [(float(ev_t[i]), int(ev_j[i]) // 2, int(ev_j[i]) % 2)
            for i in range(min(n_ev, ev_t.size))]


def _run_rk4_jit(K, cf, ci, x0, grid, dt, n_sub, lim, act, prog) -> _Run:
    n = grid.size
    X = np.zeros((n, x0.size))
    ev_t = np.zeros(64)
    ev_j = np.zeros(64, dtype=np.int64)
    a0 = np.zeros(max(len(lim), 1))
    events: list = []
    nfev = 0
    x = x0.copy()
    status, filled, t_stop = 0, 1, grid[0]
    X[0] = x
    for k0, k1 in _chunks(n, prog is not None):
        Xc = np.zeros((k1 - k0 + 1, x.size))
        st, got, t_stop, n_ev, f = K.run_rk4(cf, ci, x, float(grid[k0]), dt, k1 - k0 + 1,
                                             n_sub, lim, act, Xc, ev_t, ev_j, a0)
        nfev += f
        events += _events_from(ev_t, ev_j, n_ev)
        X[k0:k0 + got] = Xc[:got]
        filled = k0 + got
        status = st
        if st != 0:
            break
        x = Xc[-1].copy()
        if prog is not None:
            prog.update(k1 / (n - 1))
    return _Run(X, filled, status, float(t_stop), steps=(filled - 1) * n_sub, nfev=nfev,
                events=events)


def _run_adaptive_jit(K, code, cf, ci, x0, grid, tstops, rtol, atol, max_step, max_steps,
                      lim, act, prog) -> _Run:
    n = grid.size
    X = np.zeros((n, x0.size))
    ev_t = np.zeros(64)
    ev_j = np.zeros(64, dtype=np.int64)
    events: list = []
    x = x0.copy()
    h = 0.0
    steps = rej = nfev = 0
    filled = 0
    status = 0
    t_stop = float(grid[0])
    for ci_idx, (k0, k1) in enumerate(_chunks(n, prog is not None)):
        te = grid[k0:k1 + 1] if ci_idx == 0 else grid[k0 + 1:k1 + 1]
        Xc = np.zeros((te.size, x.size))
        args = (cf, ci, x, float(t_stop), float(grid[k1]), np.ascontiguousarray(te), tstops,
                rtol, atol, h, max_step, max_steps - steps, lim, act, Xc, ev_t, ev_j)
        if code == 2:  # ROS34PW2 takes its Jacobian array (see the kernel's docstring)
            args += (np.empty((x.size, x.size)),)
        st, got, t_stop, ns, nr, nf, h, n_ev, y = K.run_adaptive(code, *args)
        steps += ns
        rej += nr
        nfev += nf
        events += _events_from(ev_t, ev_j, n_ev)
        X[filled:filled + got] = Xc[:got]
        filled += got
        status = st
        if st != 0:
            break
        x = np.array(y)
        if prog is not None:
            prog.update(k1 / (n - 1))
    return _Run(X, filled, status, float(t_stop), steps=steps, rejected=rej, nfev=nfev,
                events=events)


def _rk4_step(f, t: float, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of a Python right-hand side: (new state, first stage)."""
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), k1


def _run_python(K, method, cf, ci, x0, grid, tstops, rtol, atol, max_step, max_steps,
                lim, act, calls: _Callables, dt, n_sub, prog) -> _Run:
    """scipy.integrate.solve_ivp (or a Python RK4 loop) around the compiled right-hand
    side, for Python-callable inputs and the implicit methods."""
    nl = len(lim)
    n = grid.size
    nx = x0.size
    X = np.zeros((n, nx))
    events: list = []
    nfev = 0
    steps = 0
    hold = np.zeros(nl)

    if method == "rk4":
        x = x0.copy()
        X[0] = x
        h = dt / n_sub
        for k in range(n - 1):
            t = float(grid[k])
            u = calls.torque(t, x).copy()  # sampled and held for the whole step
            K.torques_at(cf, ci, t, np.zeros(K.W_SIZE), hold)
            for j in range(nl):
                if ci[j] == be.J_TORQUE:
                    u[j] = hold[j]
            for s in range(n_sub):
                ts = t + s * h

                def f(tt, xx, u=u):
                    nonlocal nfev
                    nfev += 1
                    return K.rhs_ext(cf, ci, tt, xx, u, calls.accel(tt, xx), True)

                xold = x.copy()
                x, k1 = _rk4_step(f, ts, x, h)
                steps += 1
                if not np.all(np.isfinite(x)):
                    return _Run(X, k + 1, -3, ts, steps=steps, nfev=nfev, events=events)
                j, val = K.crossing(lim, act, ci, xold, x)
                if j >= 0:
                    f1 = f(ts + h, x)
                    hermite = np.concatenate([x, k1, f1])  # dense_root's cubic Hermite
                    he = dense_root(2, hermite, xold, h, j, val, np.empty(nx), nx) * h
                    x = _rk4_step(f, ts, xold.copy(), he)[0]
                    x[j] = val
                    events.append((ts + he, j, int(val == lim[j, 1])))
                    if act[j] == be.LIM_STOP:
                        return _Run(X, k + 1, 1, ts + he, steps=steps, nfev=nfev,
                                    events=events)
                    K.impact(cf, ci, x, j)
                    ci[j] = be.J_LOCKED
            X[k + 1] = x
            if prog is not None and k % max(1, (n - 1) // 100) == 0:
                prog.update(k / (n - 1))
        return _Run(X, n, 0, float(grid[-1]), steps=steps, nfev=nfev, events=events)

    from scipy.integrate import solve_ivp

    scipy_method = {"adaptive": "DOP853", "dop853": "DOP853", "rk45": "RK45",
                    "stiff": "Radau"}.get(method, _IMPLICIT.get(method))
    implicit = scipy_method in ("Radau", "BDF", "LSODA")
    zeros = np.zeros(nl)

    def fun(t, x):
        nonlocal nfev
        nfev += 1
        return K.rhs_ext(cf, ci, t, x, calls.torque(t, x), calls.accel(t, x), False)

    jac = None
    if implicit and not calls.inp.python:
        def jac(t, x):
            return K.jacobian(cf, ci, t, x, zeros, zeros, False)

    def make_events():
        evs = []
        for j in range(nl):
            if act[j] == be.LIM_NONE or ci[j] in (be.J_LOCKED, be.J_PRESCRIBED):
                continue
            for val, direction in ((lim[j, 0], -1.0), (lim[j, 1], 1.0)):
                def ev(t, x, j=j, val=val):
                    return x[j] - val
                ev.terminal = True
                ev.direction = direction
                ev.joint = j
                ev.value = val
                evs.append(ev)
        return evs

    t = float(grid[0])
    t_end = float(grid[-1])
    x = x0.copy()
    X[0] = x
    filled = 1
    stops = [float(v) for v in tstops if t < v < t_end] + [t_end]
    for seg_end in stops:
        while t < seg_end:
            evs = make_events()
            k_last = int(np.searchsorted(grid, seg_end, side="right"))
            te = grid[filled:k_last]
            extra = te.size == 0 or te[-1] != seg_end
            t_eval = np.append(te, seg_end) if extra else te
            kw = {"jac": jac} if jac is not None else {}
            sol = solve_ivp(fun, (t, seg_end), x, method=scipy_method, t_eval=t_eval,
                            rtol=rtol, atol=atol, max_step=max_step, events=evs or None, **kw)
            got = int(np.count_nonzero(sol.t <= te[-1])) if te.size else 0
            X[filled:filled + got] = sol.y.T[:got]
            filled += got
            if sol.status == -1:
                t_fail = float(sol.t[-1]) if sol.t.size else t
                return _Run(X, filled, -1, t_fail, steps=-1, nfev=nfev, events=events)
            if sol.status == 1:  # a joint limit
                hit = [(ev, te_[0], ye_[0]) for ev, te_, ye_ in
                       zip(evs, sol.t_events, sol.y_events) if te_.size]
                ev, t_e, y_e = min(hit, key=lambda h: h[1])
                j = ev.joint
                events.append((float(t_e), j, int(ev.value == lim[j, 1])))
                x = np.array(y_e, dtype=float)
                x[j] = ev.value
                t = float(t_e)
                if act[j] == be.LIM_STOP:
                    return _Run(X, filled, 1, t, steps=-1, nfev=nfev, events=events)
                K.impact(cf, ci, x, j)
                ci[j] = be.J_LOCKED
                continue
            x = sol.y[:, -1].copy()
            t = seg_end
            if prog is not None:
                prog.update((t - grid[0]) / max(t_end - grid[0], 1e-300))
    return _Run(X, filled, 0, t_end, steps=-1, nfev=nfev, events=events)


# ------------------------------------------------------------------ public API


def rhs_function(model: NumericModel, *, joints=None, torque=None, prescribed=None,
                 base: BaseMotion | None = None, damping=None, q0=None) -> Callable:
    """The compiled right-hand side ``f(t, x) -> x'`` with the inputs bound.

    A plain callable (about a microsecond per call from Python with numba) for use with any
    integrator; ``f.into(t, x, out)`` writes into a preallocated ``out`` instead (cheaper:
    no new array), and ``f.jacobian(t, x)`` returns df/dx (central differences of the
    compiled function).  ``x`` must be a float64 array of 2n entries; inputs must be
    :class:`Signal` objects (no Python callables).
    """
    inp = _inputs(model, joints, torque, prescribed, base)
    if inp.python:
        raise InputError("rhs_function needs Signal inputs; Python callables are only "
                         "supported by simulate()")
    q = _q0(model, q0)
    K = be.kernels(model)
    cf, ci = be.pack(model, inp.codes, inp.terms, q[:model.n_links], _damping(model, damping),
                     base is not None and base.moving)
    into = functools.partial(K.rhs_into, cf, ci)
    nx, empty = 2 * model.n, np.empty

    # A Python function around the in-place kernel, not a partial of the kernel that
    # returns a new array: numba boxing its own result costs more than np.empty (measured
    # 0.81 vs 0.97 us per call from Python, 1 link / 4 modes).
    def f(t, x):
        out = empty(nx)
        into(t, x, out)
        return out

    f.into = into
    zeros = np.zeros(model.n_links)
    f.jacobian = lambda t, x: K.jacobian(cf, ci, float(t), np.ascontiguousarray(x, float),
                                         zeros, zeros, False)
    return f


def simulate(model: NumericModel, duration: float, *, x0=None, q0=None, qd0=None,
             joints=None, torque=None, prescribed=None, base: BaseMotion | None = None,
             damping=None, method: str = "adaptive", dt: float = 1e-3, substeps="auto",
             rtol: float = 1e-8, atol=None, max_step: float = math.inf,
             max_steps: int | None = None, limits=None, on_limit: str = "stop",
             t0: float = 0.0, progress=None, label: str = "") -> SimulationResult:
    """Integrate the nonlinear model for ``duration`` s and return every signal.

    Parameters
    ----------
    model : a :class:`~fsms.NumericModel` (``fsms.build_model(params)``)
    duration : s; samples are at ``t0 + k dt`` for k = 0 .. floor(duration / dt)
    x0 : initial state [q, qd] (2n), or give ``q0`` (joint angles, or all of q) and ``qd0``
    joints : 'free' | 'locked' | 'torque' | 'prescribed', one for all joints or one per
        joint; by default 'torque' where a torque is given, 'prescribed' where a motion is
        given, else 'free'
    torque : joint torque, N m: a :class:`Signal` or number (one joint), a sequence per
        joint, a CSV path (columns t, then one per torque joint; held between samples), or a
        callable ``fn(t)`` / ``fn(t, x)`` returning one value per torque joint
    prescribed : motion of the prescribed joints: a :class:`Signal` (displacement from the
        initial angle, rad) or a sequence per joint, a :class:`MotionFunction`, or an
        :class:`AccelerationLaw` (state feedback, e.g. the paper's eq. 19)
    base : :class:`BaseMotion` of the macro manipulator (formulation 'full')
    damping : None (the rig's ``beam.damping_ratio``), modal damping ratio(s) of the beam's
        modes with the arm locked (one, or one per mode), or a full n x n matrix D
    method : 'adaptive' (= 'dop853'), 'rk45', 'stiff' (compiled ROS34PW2), 'rk4' (fixed
        step ``dt``, torque held over each step), or scipy's 'radau', 'bdf', 'lsoda'
    dt : s, sample interval of the result; for 'rk4' also the zero-order-hold period
    substeps : RK4 steps per sample; 'auto' keeps omega_max h <= 2.5 (stability) with
        omega_max the highest linear mode at q0
    rtol, atol : error tolerances of the adaptive methods; atol defaults to rtol * 1e-6
        (relative control down to micro-units: modal coordinates are often < 1e-6)
    limits : joint limits (lo, hi) in rad, one pair per joint (or None); reaching one
        stops the run (``on_limit='stop'``) or stops the joint in a perfectly plastic
        impact and holds it there (``'lock'``)
    max_steps : the adaptive methods' step budget; None sizes it from the model: 200
        steps per radian of the highest linear mode over ``duration`` plus 1e5 (more for
        an rtol below 1e-6, by (1e-6/rtol)**(1/order) of the method), far more
        than a run inside the model's range needs, so a runaway input (a 1e9 N s impulse)
        ends as a failed run in seconds instead of running for hours
    progress : True for a progress bar on runs longer than 1 s, or a callable(fraction)

    Returns
    -------
    SimulationResult
        ``status`` 'failed' keeps the samples computed so far and says where it stopped.
    """
    wall0 = time.perf_counter()
    if not isinstance(model, NumericModel):
        raise InputError(f"model must be a NumericModel from fsms.build_model (got "
                         f"{type(model).__name__})")
    duration = _finite_number("duration", duration, positive=True)
    dt = _finite_number("dt", dt, positive=True)
    t0 = _finite_number("t0", t0)
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; expected {', '.join(METHODS)}")
    rtol = _finite_number("rtol", rtol, positive=True)
    if rtol >= 1:
        raise InputError(f"rtol must be < 1 (got {rtol:g})")
    nx = 2 * model.n
    if atol is None:
        atol_arr = np.full(nx, rtol * 1e-6)
    else:
        atol_arr = np.atleast_1d(np.asarray(atol, dtype=float)).ravel()
        if atol_arr.size == 1:
            atol_arr = np.full(nx, float(atol_arr[0]))
        if atol_arr.size != nx or not np.all(np.isfinite(atol_arr)) or np.any(atol_arr <= 0):
            raise InputError(f"atol must be one positive number or {nx} of them")
    max_step = _finite_number("max_step", max_step, positive=True, allow_inf=True)
    if max_steps is not None and (not isinstance(max_steps, (int, np.integer))
                                  or max_steps < 1):
        raise InputError(f"max_steps must be a positive integer (got {max_steps!r})")
    n_samples_f = math.floor(duration / dt * (1 + 1e-12)) + 1
    if n_samples_f < 2:
        raise InputError(f"duration {duration:g} s is shorter than one sample interval "
                         f"dt = {dt:g} s")
    # the result holds about 6 arrays of 2n + a few values per sample: refuse before
    # allocating rather than fail (or swap) half way
    need = n_samples_f * (6 * 2 * model.n + 16) * 8
    if need > MEMORY_BUDGET:
        raise InputError(f"duration {duration:g} s at dt = {dt:g} s is {n_samples_f:.3g} "
                         f"samples, about {need / 2**30:.3g} GiB of results (the budget is "
                         f"{MEMORY_BUDGET / 2**30:g} GiB): use a larger dt or a shorter "
                         "duration")
    n_samples = int(n_samples_f)

    inp = _inputs(model, joints, torque, prescribed, base)
    x = _initial_state(model, x0, q0, qd0)
    nl = model.n_links
    for j, m in enumerate(inp.modes):
        if m == "locked" and x[model.n + j] != 0:
            raise InputError(f"joint {j + 1} is locked but its initial rate is "
                             f"{x[model.n + j]:g} rad/s")
    q_joint0 = x[:nl].copy()
    calls = _Callables(inp, nl)
    for j, m in enumerate(inp.modes):
        if m != "prescribed":
            continue
        if inp.codes[j] == be.J_PRESCRIBED:
            s, s1, _ = inp.signals[f"prescribed_{j + 1}"].derivatives(t0)
            x[j] = q_joint0[j] + float(s)
            x[model.n + j] = float(s1)
        elif inp.motion_fn is not None:
            s, s1, _ = calls.motion(t0)
            k = calls.pj.index(j)
            x[j] = q_joint0[j] + s[k]
            x[model.n + j] = s1[k]
    D = _damping(model, damping)
    moving = base is not None and base.moving
    lim, act = _limits(model, limits, on_limit, x, inp.modes)
    grid = t0 + dt * np.arange(n_samples)
    t_end = float(grid[-1])
    stops = [s.breakpoints() for s in (inp.signals or {}).values()]
    tstops = np.unique(np.concatenate(stops)) if stops else np.zeros(0)
    tstops = np.ascontiguousarray(tstops[(tstops > t0) & (tstops < t_end)])
    n_sub = 1
    if method == "rk4":
        if substeps == "auto":
            n_sub = _auto_substeps(model, x, inp.modes, dt)
        elif isinstance(substeps, (int, np.integer)) and substeps >= 1:
            n_sub = int(substeps)
        else:
            raise InputError(f"substeps must be 'auto' or a positive integer (got {substeps!r})")

    if max_steps is None:
        w_max = _auto_substeps(model, x, inp.modes, 1.0) * RK4_STABILITY
        # no linear modes (a model that cannot be linearized): the former fixed budget
        # a tighter rtol needs more steps, the more so the lower the method's order
        order = {"rk45": 5, "stiff": 3, "rk4": 4}.get(method, 8 if method in ("adaptive",
                                                                             "dop853") else 3)
        per_rad = 200 * max(1.0, (1e-6 / rtol) ** (1 / order))
        max_steps = (int(min(1e5 + per_rad * duration * w_max, 5e7)) if w_max > 0
                     else 50_000_000)
    if method == "rk4" and n_sub * (n_samples - 1) > max_steps:
        raise InputError(f"rk4: {n_sub} substeps x {n_samples - 1} samples is "
                         f"{n_sub * (n_samples - 1):.3g} steps, above the step budget "
                         f"{max_steps:.3g} (max_steps): use fewer substeps or 'auto'")
    K = be.kernels(model)
    cf, ci0 = be.pack(model, inp.codes, inp.terms, q_joint0, D, moving)
    ci = ci0.copy()  # the kernels lock joints in place when they hit a stop
    if inp.python or method in _IMPLICIT:
        entry = "rhs_ext"
    else:
        entry = "run_rk4" if method == "rk4" else "run_adaptive"
    with be.first_call(K, model, entry, "post"):  # numba compiles these on first use
        prog = _Progress(progress, label or "simulating") if progress else None
        try:
            if inp.python or method in _IMPLICIT:
                run = _run_python(K, method, cf, ci, x, grid, tstops, rtol, atol_arr,
                                  max_step, max_steps, lim, act, calls, dt, n_sub, prog)
            elif method == "rk4":
                run = _run_rk4_jit(K, cf, ci, x, grid, dt, n_sub, lim, act, prog)
            else:
                code = {"rk45": 1, "stiff": 2}.get(method, 0)
                run = _run_adaptive_jit(K, code, cf, ci, x, grid, tstops, rtol, atol_arr,
                                        max_step, max_steps, lim, act, prog)
        finally:
            if prog is not None:
                prog.close()
        integ_time = time.perf_counter() - wall0
        res = _assemble(model, K, cf, ci0, inp, calls, grid, run, lim, act, q_joint0)
    wall = time.perf_counter() - wall0
    meta = _metadata(model, inp, method, rtol, atol_arr, dt, n_sub, x, t0, duration, damping,
                     D, lim, act, on_limit, run, wall, integ_time, label)
    return SimulationResult(**res, metadata=meta)


def _assemble(model, K, cf, ci0, inp: _Inputs, calls: _Callables, grid, run: _Run, lim, act,
              q_joint0) -> dict[str, Any]:
    n, nl, nm = model.n, model.n_links, model.n_modes
    m = run.k
    T = np.ascontiguousarray(grid[:m])
    X = np.ascontiguousarray(run.X[:m])
    U = np.zeros((m, nl))
    A = np.zeros((m, nl))
    ext = 0
    if inp.python:
        for k in range(m):
            U[k] = calls.torque(float(T[k]), X[k])
            A[k] = calls.accel(float(T[k]), X[k])
        ext = 1 if inp.torque_fn is not None else 0
        if ext:  # signal-driven torque joints keep their channel value
            for k in range(m):
                hold = np.zeros(nl)
                K.torques_at(cf, ci0, float(T[k]), np.zeros(K.W_SIZE), hold)
                for j in range(nl):
                    if ci0[j] == be.J_TORQUE:
                        U[k, j] = hold[j]
    Q, QD, QDD = (np.zeros((m, n)) for _ in range(3))
    TAU = np.zeros((m, nl))
    BASE = np.zeros((m, 5))
    Y = np.zeros((m, len(model.output_names)))
    E = np.zeros(m)
    P = np.zeros((m, nm))
    # joints locked by a stop change the equations from the event on: post in segments
    ci = ci0.copy()
    cuts = [(t_e, j) for t_e, j, _ in (run.events or []) if act[j] == be.LIM_LOCK]
    k0 = 0
    for t_e, j in cuts + [(math.inf, -1)]:
        k1 = m if not math.isfinite(t_e) else int(np.searchsorted(T, t_e, side="right"))
        if k1 > k0:
            seg = [np.zeros((k1 - k0,) + a.shape[1:]) for a in (Q, QD, QDD, TAU, BASE, Y, E,
                                                                  P)]
            K.post(cf, ci, T[k0:k1].copy(), X[k0:k1].copy(), U[k0:k1].copy(),
                   A[k0:k1].copy(), ext, *seg)
            for dst, src in zip((Q, QD, QDD, TAU, BASE, Y, E, P), seg):
                dst[k0:k1] = src
            k0 = k1
        if j >= 0:
            ci[j] = be.J_LOCKED
    if inp.motion_fn is not None:  # prescribed joints follow the function exactly
        for k in range(m):
            s, s1, _ = calls.motion(float(T[k]))
            for i, j in enumerate(calls.pj):
                Q[k, j] = q_joint0[j] + s[i]
                QD[k, j] = s1[i]
    events = [{"t": t_e, "joint": j + 1, "limit": float(lim[j, side]),
               "action": "stop" if act[j] == be.LIM_STOP else "lock"}
              for t_e, j, side in (run.events or [])]
    status_code = run.status
    if status_code == 0:
        status, message = "success", ""
    elif status_code == 1:
        e = events[-1]
        status = "event"
        message = (f"joint {e['joint']} reached its limit {e['limit']:g} rad at "
                   f"t = {e['t']:.6g} s; stopped")
    else:
        status = "failed"
        why = {-1: "the step size fell below the smallest step representable (a stiff or "
                   "singular problem, or an unstable input)",
               -2: f"the step budget ({run.steps} steps) was spent: the motion is far "
                   "outside what the model resolves (a runaway input?) or max_steps is "
                   "too small",
               -3: "the state became non-finite (unstable: use a smaller dt or more "
                   "substeps, or an adaptive method)",
               -4: "the system matrix became singular"}.get(status_code, "unknown error")
        message = (f"integration stopped at t = {run.t_stop:.6g} s: {why}; kept {m} of "
                   f"{grid.size} samples (to t = {T[-1]:.6g} s)" if m else
                   f"integration failed at t = {run.t_stop:.6g} s: {why}")
    outputs = {name: Y[:, i] for i, name in enumerate(model.output_names)}
    return {"t": T, "q": Q, "qd": QD, "qdd": QDD, "u": TAU, "base": BASE, "energy": E,
            "coupling_momentum": P, "outputs": outputs, "dofs": model.dofs,
            "status": status, "message": message, "events": tuple(events)}


def _metadata(model, inp, method, rtol, atol, dt, n_sub, x0, t0, duration, damping, D, lim,
              act, on_limit, run: _Run, wall, integ_time, label) -> dict[str, Any]:
    s = model.spec
    md: dict[str, Any] = {
        "fsms_version": __version__, "backend": jit.backend(),
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "label": label, "params_name": model.params.name, "params": to_dict(model.params),
        "model": {"formulation": s.formulation, "n_links": s.n_links, "n_modes": s.n_modes,
                  "basis": s.basis, "dofs": list(model.dofs)},
        "method": method, "dt": dt, "t0": t0, "duration": duration, "x0": x0.tolist(),
        "joints": list(inp.modes), "inputs": inp.described or {},
        "damping": "model" if damping is None else np.asarray(damping).tolist(),
        # steps of scipy's integrators are not reported by solve_ivp: None
        "steps": int(run.steps) if run.steps >= 0 else None,
        "rejected_steps": int(run.rejected) if run.steps >= 0 else None,
        "rhs_evaluations": int(run.nfev), "wall_time_s": wall,
        "integration_time_s": integ_time,
    }
    if method == "rk4":
        md["substeps"] = n_sub
    else:
        md["rtol"] = rtol
        md["atol"] = float(atol[0]) if np.all(atol == atol[0]) else atol.tolist()
    if np.any(act):
        md["limits"] = [list(map(float, r)) if a else None for r, a in zip(lim, act)]
        md["on_limit"] = on_limit
    return md
