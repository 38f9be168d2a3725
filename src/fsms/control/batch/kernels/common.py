"""Compiled pieces every batch kernel shares: the joint limits, the zeta fit of the first
locked mode's energy, one row of :data:`fsms.control.batch.METRICS`, and the coupling law's
scalar inverse (:func:`fsms.control.dls.dls_inverse_1`, re-exported for the kernels)."""

from __future__ import annotations

import numpy as np

from fsms.control.dls import dls_inverse_1
from fsms.jit.backend import njit

__all__ = ["FIT_FLOOR", "dls_inverse_1", "fit_add", "fit_zeta", "saturate", "summary",
           "torque_limit"]

#: the zeta fit of the first locked mode's energy uses the decay down to this fraction of
#: its initial energy (40 dB), see :func:`fit_add`
FIT_FLOOR = 1e-4


@njit(inline="always")
def saturate(a, qdr, rate, accel, dt):
    """The law's joint acceleration a after the rate limit (the rate one sample ahead
    within +-rate: a stiff 1/dt rate loop where a continuous law is integrated) and the
    acceleration limit +-accel (the limits as scalars: no array that a vectorised caller
    would have to assume aliases its work array)."""
    u = min(max(a, (-rate - qdr) / dt), (rate - qdr) / dt)
    return min(max(u, -accel), accel)


@njit(inline="always")
def torque_limit(a, tau0, taua, tmax):
    """(a, tau): the torque tau0 + taua a that realises a, clipped to +-tmax; past the
    limit the joint is driven by the limit torque and a follows from it."""
    tau = tau0 + taua * a
    ts = min(max(tau, -tmax), tmax)
    if ts != tau:
        return (ts - tau0) / taua, ts
    return a, tau


@njit(inline="always")
def fit_add(st, sy, stt, sty, ns, on, t, e, e0):
    """One point (t, log e) of the log-linear fit of the mode energy's decay, while ``on``.
    The fit ends for good once e falls below FIT_FLOOR e0: past that the mode is gone and
    what is left of its energy is the slow home-regulation tail, which would flatten the
    slope (a strongly damped mode would score less than a weakly damped one)."""
    if on > 0.0 and e > 0.0:
        if e < FIT_FLOOR * e0:
            return st, sy, stt, sty, ns, 0.0
        y = np.log(e)
        return st + t, sy + y, stt + t * t, sty + t * y, ns + 1.0, on
    return st, sy, stt, sty, ns, on


@njit(inline="always")
def fit_zeta(st, sy, stt, sty, ns, w1):
    """zeta = -slope / (2 omega_1) of the fit's sums (0 without two points)."""
    slope = 0.0
    den = ns * stt - st * st
    if ns > 1.0 and den > 0.0:
        slope = (ns * sty - st * sy) / den
    return -slope / (2.0 * w1)


@njit(inline="always")
def summary(o, ok, zeta, e0, e1, pj, pr, pa, pt, fsat):
    """One row of METRICS."""
    o[0] = zeta if ok > 0.0 else np.nan
    o[1] = e1 / e0 if (e0 > 0.0 and ok > 0.0) else np.nan
    o[2] = pj
    o[3] = pr
    o[4] = pa
    o[5] = pt
    o[6] = ok
    o[7] = fsat
