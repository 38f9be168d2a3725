"""Evaluation of input signals inside compiled code (value, first and second derivative).

A signal is a sum of *terms*; each term is a kind code and a run of numbers in a float
data array.  The kinds cover everything the simulation engine offers (tables from CSV,
smooth rest-to-rest profiles, sine sweeps, band-limited random signals), so inputs are
evaluated without calling back into Python.  :mod:`fsms.simulate.signals` builds the data;
this module only evaluates it.  Arrays are indexed with offsets instead of slicing: views
cost reference-count traffic in numba, and these functions run at every stage of every step.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit.backend import njit

CONST, ZOH, LINEAR, PPOLY, PROFILE, CHIRP = 0, 1, 2, 3, 4, 5
PROFILE_QUINTIC, PROFILE_CYCLOIDAL = 0, 1
CHIRP_LINEAR, CHIRP_LOG = 0, 1


@njit(signature="int64(float64[::1], int64, int64, float64)")
def _interval(d, i0, m, t):
    """k with d[i0+k] <= t < d[i0+k+1]; -1 before d[i0], m-1 from d[i0+m-1] on."""
    if t < d[i0]:
        return -1
    if t >= d[i0 + m - 1]:
        return m - 1
    lo = 0
    hi = m - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if d[i0 + mid] <= t:
            lo = mid
        else:
            hi = mid
    return lo


@njit(signature="void(int64, float64[::1], int64, float64, float64[::1], int64)")
def eval_term(kind, d, i0, t, out, o0):
    """Add the value of the term stored at d[i0:] and its first two time derivatives at
    ``t`` to out[o0], out[o0 + 1], out[o0 + 2]."""
    if kind == CONST:
        out[o0] += d[i0]
    elif kind == ZOH or kind == LINEAR:
        m = int(d[i0])
        ts = i0 + 1
        vs = i0 + 1 + m
        k = _interval(d, ts, m, t)
        if k < 0:
            out[o0] += d[vs]
        elif k >= m - 1:
            out[o0] += d[vs + m - 1]
        elif kind == ZOH:
            out[o0] += d[vs + k]
        else:
            slope = (d[vs + k + 1] - d[vs + k]) / (d[ts + k + 1] - d[ts + k])
            out[o0] += d[vs + k] + slope * (t - d[ts + k])
            out[o0 + 1] += slope
    elif kind == PPOLY:
        m = int(d[i0])  # intervals; breaks at d[i0+1 .. i0+1+m]
        xs = i0 + 1
        k = _interval(d, xs, m + 1, t)
        hold = False
        if k < 0:
            k = 0
            dt = 0.0
            hold = True
        elif k >= m:
            k = m - 1
            dt = d[xs + m] - d[xs + k]
            hold = True
        else:
            dt = t - d[xs + k]
        c = xs + m + 1 + 4 * k
        c3 = d[c]
        c2 = d[c + 1]
        c1 = d[c + 2]
        c0 = d[c + 3]
        out[o0] += ((c3 * dt + c2) * dt + c1) * dt + c0
        if not hold:
            out[o0 + 1] += (3.0 * c3 * dt + 2.0 * c2) * dt + c1
            out[o0 + 2] += 6.0 * c3 * dt + 2.0 * c2
    elif kind == PROFILE:
        t0 = d[i0]
        T = d[i0 + 1]
        A = d[i0 + 2]
        shape = int(d[i0 + 3])
        if t <= t0:
            return
        if t >= t0 + T:
            out[o0] += A
            return
        tau = (t - t0) / T
        if shape == PROFILE_QUINTIC:
            s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
            s1 = 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)
            s2 = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
        else:
            w = 2.0 * math.pi
            s = tau - math.sin(w * tau) / w
            s1 = 1.0 - math.cos(w * tau)
            s2 = w * math.sin(w * tau)
        out[o0] += A * s
        out[o0 + 1] += A * s1 / T
        out[o0 + 2] += A * s2 / (T * T)
    elif kind == CHIRP:
        t0 = d[i0]
        T = d[i0 + 1]
        A = d[i0 + 2]
        f0 = d[i0 + 3]
        f1 = d[i0 + 4]
        method = int(d[i0 + 5])
        ramp = d[i0 + 6]
        phi0 = d[i0 + 7]
        tau = t - t0
        if tau < 0.0 or tau > T:
            return
        two_pi = 2.0 * math.pi
        if method == CHIRP_LOG and f1 != f0:
            lk = math.log(f1 / f0)
            g = math.exp(lk * tau / T)
            ph = phi0 + two_pi * f0 * T * (g - 1.0) / lk
            ph1 = two_pi * f0 * g
            ph2 = ph1 * lk / T
        else:
            ph = phi0 + two_pi * (f0 * tau + 0.5 * (f1 - f0) * tau * tau / T)
            ph1 = two_pi * (f0 + (f1 - f0) * tau / T)
            ph2 = two_pi * (f1 - f0) / T
        w = 1.0
        w1 = 0.0
        w2 = 0.0
        if ramp > 0.0:
            k = math.pi / ramp
            if tau < ramp:
                w = 0.5 * (1.0 - math.cos(k * tau))
                w1 = 0.5 * k * math.sin(k * tau)
                w2 = 0.5 * k * k * math.cos(k * tau)
            elif tau > T - ramp:
                sg = T - tau
                w = 0.5 * (1.0 - math.cos(k * sg))
                w1 = -0.5 * k * math.sin(k * sg)
                w2 = 0.5 * k * k * math.cos(k * sg)
        s = math.sin(ph)
        c = math.cos(ph)
        out[o0] += A * w * s
        out[o0 + 1] += A * (w1 * s + w * ph1 * c)
        out[o0 + 2] += A * (w2 * s + 2.0 * w1 * ph1 * c + w * (ph2 * c - ph1 * ph1 * s))


@njit(signature="void(float64, int64[::1], int64, int64, float64[::1], int64, int64, "
                 "float64[::1], int64)")
def eval_channels(t, ci, c0, nt, cf, f0, nch, out, o0):
    """Evaluate the ``nt`` terms described at ci[c0:] (kinds, channels, offsets, each nt
    long) with data at cf[f0 + offset] into out[o0 + 3 * channel + 0..2] (zeroed first)."""
    for i in range(3 * nch):
        out[o0 + i] = 0.0
    for k in range(nt):
        eval_term(ci[c0 + k], cf, f0 + ci[c0 + 2 * nt + k], t, out, o0 + 3 * ci[c0 + nt + k])


@njit
def eval_many(kinds, offs, data, ts):
    """Value and derivatives of one signal (all its terms summed) at each time in ``ts``."""
    res = np.zeros((ts.shape[0], 3))
    flat = np.zeros(3)
    for i in range(ts.shape[0]):
        flat[0] = 0.0
        flat[1] = 0.0
        flat[2] = 0.0
        for k in range(kinds.shape[0]):
            eval_term(kinds[k], data, offs[k], ts[i], flat, 0)
        res[i, 0] = flat[0]
        res[i, 1] = flat[1]
        res[i, 2] = flat[2]
    return res
