"""Integrator building blocks shared by every compiled kernel (structure-independent).

Tableaus (DOP853 and RK45 from scipy, ROS34PW2), scipy's step-size rule, the initial-step
norms, dense output (DOP853/RK45 interpolants, cubic Hermite), event location by bisection
on the dense output, RK4 stage arithmetic and the bookkeeping of samples, input
discontinuities and events.  The integrator loops themselves call the model's right-hand
side, so they live in the kernel templates (``fsms/simulate/_kernels.py``) and are compiled
per model structure; everything here is compiled once and cached with this file.
"""

import math

import numpy as np

from ._tableaus import TABLEAUS
from .backend import njit

__all__ = ["DOP_A", "DOP_AX", "DOP_B", "DOP_C", "DOP_CX", "DOP_D", "DOP_E3", "DOP_E5",
           "MAX_FACTOR", "MIN_FACTOR", "RK_A", "RK_B", "RK_C", "RK_E", "RK_P", "RW_A",
           "RW_B", "RW_BH", "RW_G", "RW_GM", "SAFETY", "control_step", "dense_eval",
           "dense_root", "dense_samples", "hermite_data", "hold_samples",
           "initial_step_guess", "min_step", "next_bound", "record_event", "rk4_combine",
           "rk4_stage", "skip_stops", "step_to"]


def _table(name: str) -> np.ndarray:
    shape, values = TABLEAUS[name]
    return np.ascontiguousarray(np.array(values, dtype=np.float64).reshape(shape))


# explicit Runge-Kutta pairs, exactly scipy's (so the steps match solve_ivp)
DOP_A, DOP_B, DOP_C = _table("DOP_A"), _table("DOP_B"), _table("DOP_C")
DOP_E3, DOP_E5, DOP_D = _table("DOP_E3"), _table("DOP_E5"), _table("DOP_D")
DOP_AX, DOP_CX = _table("DOP_AX"), _table("DOP_CX")
RK_A, RK_B, RK_C, RK_E, RK_P = (_table("RK_A"), _table("RK_B"), _table("RK_C"),
                                _table("RK_E"), _table("RK_P"))

# Rang & Angermann (2005) ROS34PW2: 4-stage Rosenbrock-W method of order 3 with an
# embedded order-2 solution, L-stable and stiffly accurate; as a W-method it keeps its
# order with an approximate Jacobian, so a finite-difference one is enough.
RW_G = 0.435866521508459
RW_A = np.array([[0.0, 0.0, 0.0, 0.0],
                 [0.87173304301691801, 0.0, 0.0, 0.0],
                 [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
                 [0.0, 0.0, 1.0, 0.0]])
RW_GM = np.array([[0.0, 0.0, 0.0, 0.0],
                  [-0.87173304301691801, 0.0, 0.0, 0.0],
                  [-0.90338057013044082, 0.054180672388095326, 0.0, 0.0],
                  [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, 0.0]])
RW_B = np.array([0.24212380706095346, -1.2232505839045147, 1.5452602553351020,
                 0.435866521508459])
RW_BH = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295])

# scipy's step-size control (scipy.integrate._ivp.rk)
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0

_V = "float64[::1]"
_M = "float64[:, ::1]"


@njit(signature="Tuple((float64, boolean))(float64, float64, boolean, float64, boolean)")
def control_step(h_abs, err, finite, expo, rejected):
    """scipy's rule: the next |h| after a step with error norm ``err`` (``expo`` = -1 /
    (order + 1)) and whether the step is accepted.  A non-finite step shrinks by
    MIN_FACTOR; after a rejection in the same step the size does not grow."""
    if not finite or not math.isfinite(err):
        return h_abs * MIN_FACTOR, False
    if err < 1.0:
        if err == 0.0:
            factor = MAX_FACTOR
        else:
            factor = min(MAX_FACTOR, SAFETY * err ** expo)
        if rejected:
            factor = min(1.0, factor)
        return h_abs * factor, True
    return h_abs * max(MIN_FACTOR, SAFETY * err ** expo), False


@njit(signature=f"Tuple((float64, float64, float64))({_V}, {_V}, {_V}, float64, {_V}, int64)")
def initial_step_guess(y, f, atol, rtol, sc, nx):
    """First guess of scipy's select_initial_step: (h0, d0, d1); sc gets the error
    scales atol + |y| rtol."""
    d0 = 0.0
    d1 = 0.0
    for i in range(nx):
        sc[i] = atol[i] + abs(y[i]) * rtol
        d0 += (y[i] / sc[i]) ** 2
        d1 += (f[i] / sc[i]) ** 2
    d0 = math.sqrt(d0 / nx)
    d1 = math.sqrt(d1 / nx)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    return h0, d0, d1


@njit(signature="float64(float64)")
def min_step(t):
    """Smallest step scipy takes at time t."""
    return 10.0 * abs(np.nextafter(t, np.inf) - t)


@njit(signature=f"int64({_V}, int64, float64)")
def skip_stops(tstops, ks, t):
    """Index of the first input discontinuity after t (from ks on)."""
    while ks < tstops.shape[0] and tstops[ks] <= t:
        ks += 1
    return ks


@njit(signature=f"Tuple((float64, boolean))({_V}, int64, float64)")
def next_bound(tstops, ks, t1):
    """Where the next step must end: (bound, True) at the next input discontinuity before
    t1, else (t1, False)."""
    if ks < tstops.shape[0] and tstops[ks] < t1:
        return tstops[ks], True
    return t1, False


@njit(signature="Tuple((float64, float64, float64))(float64, float64, float64, boolean)")
def step_to(t, h_abs, t_bound, at_stop):
    """The step from t of size about h_abs, ending at t_bound if it would pass it:
    (t_new, h, t_left), where stages at t_left = t_new see the left limit of an input
    discontinuity at the bound."""
    tnew = t + h_abs
    if tnew >= t_bound:
        tnew = t_bound
    t_left = tnew
    if at_stop and tnew == t_bound:
        t_left = np.nextafter(tnew, -np.inf)
    return tnew, tnew - t, t_left


@njit(signature=f"int64({_V}, int64, float64, {_V}, {_M}, int64)")
def hold_samples(t_eval, ke, t, y, X, nx):
    """X[k] = y for the samples t_eval[k] <= t from ke on; returns the next sample."""
    while ke < t_eval.shape[0] and t_eval[ke] <= t:
        for i in range(nx):
            X[ke, i] = y[i]
        ke += 1
    return ke


@njit(signature=f"int64({_V}, int64[::1], int64, float64, int64, float64, float64)")
def record_event(ev_t, ev_j, n_ev, te, j, val, upper):
    """Note that joint j reached limit ``val`` at te (code 2 j + 1 at its upper limit);
    returns the new number of events (those beyond the arrays' size are only counted)."""
    if n_ev < ev_t.shape[0]:
        ev_t[n_ev] = te
        ev_j[n_ev] = 2 * j + (1 if val == upper else 0)
    return n_ev + 1


# ------------------------------------------------------------------ fixed step (RK4)


@njit(signature=f"void({_V}, {_V}, int64, float64, {_V}, int64)")
def rk4_stage(x, kk, k0, c, xs, nx):
    """Stage state xs = x + c kk[k0:k0+nx]."""
    for i in range(nx):
        xs[i] = x[i] + c * kk[k0 + i]


@njit(signature=f"void({_V}, {_V}, float64, int64)")
def rk4_combine(x, kk, h, nx):
    """x += h/6 (k1 + 2 k2 + 2 k3 + k4), the stages stored one after another in kk."""
    for i in range(nx):
        x[i] += h / 6.0 * (kk[i] + 2.0 * kk[nx + i] + 2.0 * kk[2 * nx + i] + kk[3 * nx + i])


# ------------------------------------------------------------------ dense output, events


@njit(signature=f"void({_V}, {_V}, {_V}, {_V}, int64)")
def hermite_data(F, y1, f0, f1, nx):
    """F = [y1 | f0 | f1]: the data of :func:`dense_eval`'s cubic Hermite (method 2)."""
    for i in range(nx):
        F[i] = y1[i]
        F[nx + i] = f0[i]
        F[2 * nx + i] = f1[i]


@njit(signature=f"void(int64, {_V}, {_V}, float64, float64, {_V}, int64, int64, int64)")
def dense_eval(method, F, y, h, s, out, j0, j1, nx):
    """Interpolated state at fraction s of the step of size h from y, components j0..j1-1.
    F holds the interpolation data: method 0 = DOP853's coefficients (7 nx), 1 = RK45's
    (4 nx), 2 = the cubic Hermite through both ends, [y1 | f0 | f1] (3 nx, f = slopes;
    for ROS34PW2 and RK4)."""
    if method == 2:
        h00 = (1.0 + 2.0 * s) * (1.0 - s) * (1.0 - s)
        h10 = s * (1.0 - s) * (1.0 - s)
        h01 = s * s * (3.0 - 2.0 * s)
        h11 = s * s * (s - 1.0)
        for i in range(j0, j1):
            out[i] = h00 * y[i] + h10 * h * F[nx + i] + h01 * F[i] + h11 * h * F[2 * nx + i]
    elif method == 0:
        for i in range(j0, j1):
            v = 0.0
            for k in range(7):
                v += F[(6 - k) * nx + i]
                if k % 2 == 0:
                    v *= s
                else:
                    v *= 1.0 - s
            out[i] = v + y[i]
    else:
        for i in range(j0, j1):
            p = s
            v = 0.0
            for k in range(4):
                v += F[k * nx + i] * p
                p *= s
            out[i] = y[i] + h * v


@njit(signature=f"float64(int64, {_V}, {_V}, float64, int64, float64, {_V}, int64)")
def dense_root(method, F, y, h, j, val, yi, nx):
    """Fraction of the step where component j of the dense output (:func:`dense_eval`)
    crosses ``val``: 60 bisections, to the last bit of the fraction; the upper end, past the
    crossing (yi: scratch)."""
    a = 0.0
    b = 1.0
    sgn = y[j] - val
    for _ in range(60):
        mid = 0.5 * (a + b)
        dense_eval(method, F, y, h, mid, yi, j, j + 1, nx)
        if (yi[j] - val > 0.0) == (sgn > 0.0):
            a = mid
        else:
            b = mid
    return b


@njit(signature=f"int64(int64, {_V}, {_V}, float64, float64, float64, {_V}, int64, {_M}, "
                f"{_V}, int64)")
def dense_samples(method, F, y, h, t, t_until, t_eval, ke, X, yi, nx):
    """X[k] from the dense output of the step [t, t + h] for t_eval[k] <= t_until."""
    while ke < t_eval.shape[0] and t_eval[ke] <= t_until:
        dense_eval(method, F, y, h, (t_eval[ke] - t) / h, yi, 0, nx, nx)
        for i in range(nx):
            X[ke, i] = yi[i]
        ke += 1
    return ke
