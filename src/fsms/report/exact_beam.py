"""Exact natural frequencies of a clamped Euler-Bernoulli beam carrying a rigid tip body.

The reference of the report's convergence section: the continuum solution, which does not
use the assumed-modes model.  A small copy of the test suite's independent reference
(``tests/reference/exact_beam.py``, derived and checked there against the textbook
cantilever and tip-mass roots), kept in the package because an installed fsms has no
``tests/``; ``tests/test_report.py`` checks that both give the same numbers.

The beam (stiffness EI, mass per length rho, length L) carries at x = L a body with kinetic
energy 1/2 [w', th'] Mt [w', th']^T on the tip displacement w and slope th,
Mt = [[m, S], [S, J]].  With u = b L (omega^2 = b^4 EI / rho) and mu = m / (rho L),
sigma = S / (rho L^2), j = J / (rho L^3), D = mu j - sigma^2, the frequency equation is

    (1 + D u^4) + (1 - D u^4) cos u cosh u + mu u (cos u sinh u - sin u cosh u)
        - j u^3 (sin u cosh u + cos u sinh u) - 2 sigma u^2 sin u sinh u = 0,

evaluated divided by cosh u and by a positive polynomial in u (no overflow, roots kept).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..errors import InputError

__all__ = ["exact_frequencies_hz", "link_tip_matrix"]


def _frequency_function(u: float, mu: float, sigma: float, j: float) -> float:
    e = math.exp(-u)
    sech = 2.0 * e / (1.0 + e * e)
    c, s, th = math.cos(u), math.sin(u), math.tanh(u)
    D = mu * j - sigma * sigma
    u2 = u * u
    val = ((1.0 + D * u2 * u2) * sech + (1.0 - D * u2 * u2) * c + mu * u * (c * th - s)
           - j * u2 * u * (s + c * th) - 2.0 * sigma * u2 * s * th)
    return val / (1.0 + mu * u + 2.0 * abs(sigma) * u2 + j * u2 * u + D * u2 * u2)


def _roots(k: int, mu: float, sigma: float, j: float, u_max: float = 200.0,
           step: float = 2e-3) -> list[float]:
    """First k roots u = b L: a scan for sign changes, each refined by brentq."""
    def f(u):
        return _frequency_function(u, mu, sigma, j)

    out: list[float] = []
    u0, f0 = 1e-6, f(1e-6)
    while len(out) < k:
        u1 = u0 + step
        if u1 > u_max:
            raise RuntimeError(f"found only {len(out)} of {k} roots below u = {u_max}")
        f1 = f(u1)
        if f0 == 0.0:
            out.append(u0)
        elif f0 * f1 < 0.0:
            out.append(brentq(f, u0, u1, xtol=1e-14, rtol=1e-15, maxiter=200))
        u0, f0 = u1, f1
    return out


def exact_frequencies_hz(EI: float, rho: float, L: float, tip, k: int) -> np.ndarray:
    """First ``k`` natural frequencies (Hz) of the clamped beam with 2x2 tip inertia ``tip``
    acting on (w(L), w'(L)): [[m, S], [S, J]] in kg, kg m, kg m^2."""
    tip = np.asarray(tip, dtype=float)
    mu = tip[0, 0] / (rho * L)
    sigma = 0.5 * (tip[0, 1] + tip[1, 0]) / (rho * L**2)
    j = tip[1, 1] / (rho * L**3)
    if mu < 0 or j < 0 or sigma * sigma > mu * j * (1 + 1e-12) + 1e-300:
        raise InputError("tip inertia matrix must be positive semi-definite")
    u = np.array(_roots(k, mu, sigma, j))
    return u**2 * math.sqrt(EI / (rho * L**4)) / (2 * math.pi)


def link_tip_matrix(m: float, c: float, J_c: float, q0: float, joint: str) -> np.ndarray:
    """Tip inertia on (w(L), w'(L)) of one rigid link (mass m, centre of mass c from the
    joint, inertia J_c about it) at angle q0 to the tip tangent, joint ``locked`` or
    ``free`` (then the link's own equation eliminates its angle: a pure tip mass
    m - (m c cos q0)^2 / (m c^2 + J_c))."""
    Jo = m * c * c + J_c
    S = m * c * math.cos(q0)
    if joint == "locked":
        return np.array([[m, S], [S, Jo]])
    if joint == "free":
        if Jo <= 0:
            raise InputError("a free joint needs m c^2 + J_c > 0")
        return np.array([[m - S * S / Jo, 0.0], [0.0, 0.0]])
    raise InputError(f"joint must be 'locked' or 'free' (got {joint!r})")
