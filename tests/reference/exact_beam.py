"""Exact (continuum) natural frequencies of a clamped Euler-Bernoulli beam with a rigid tip body.

Independent reference for the tests: nothing here imports ``fsms``.

Model
-----
Beam of bending stiffness EI, mass per length rho and length L, clamped at x = 0.  At x = L it
carries a rigid body whose kinetic energy, to first order, is

    T_tip = 1/2 [wd_L, thd_L] Mt [wd_L, thd_L]^T,    Mt = [[m, S], [S, J]],

with w_L = w(L) the tip displacement and th_L = w'(L) the tip slope.

Boundary conditions at the tip (Hamilton's principle).  With V = 1/2 int EI w''^2 dx,

    delta V = [EI w'' delta w']_0^L - [EI w''' delta w]_0^L + int EI w'''' delta w dx,

and, after integrating the kinetic term by parts in time,

    delta int T dt = -int ( int rho wdd delta w dx
                           + (m wdd_L + S thdd_L) delta w_L + (S wdd_L + J thdd_L) delta th_L ) dt.

The coefficients of the arbitrary delta th_L and delta w_L must vanish:

    EI w''(L) + S wdd_L + J thdd_L = 0,        EI w'''(L) - m wdd_L - S thdd_L = 0,

i.e. for harmonic motion (wdd = -omega^2 w)

    EI w''(L)  - omega^2 (S w_L + J th_L) = 0,
   -EI w'''(L) - omega^2 (m w_L + S th_L) = 0.

With the clamped solution w = A (cosh bx - cos bx) + B (sinh bx - sin bx), omega^2 = b^4 EI / rho
and the dimensionless u = b L, mu = m / (rho L), sigma = S / (rho L^2), j = J / (rho L^3), the
two conditions are a homogeneous 2x2 system in (A, B).  Its rows, divided by EI b^2 and EI b^3:

    row 1 = (ch + c, sh + s) - u^2 sigma (ch - c, sh - s) - u^3 j (sh + s, ch - c)
    row 2 = -(sh - s, ch + c) - u mu (ch - c, sh - s) - u^2 sigma (sh + s, ch - c)

(ch = cosh u, c = cos u, ...).  :func:`determinant_rows` evaluates the 2x2 determinant of these
rows directly (each divided by cosh u); its leading terms cancel, so it is only accurate for
u below ~25.  Expanding it with ch^2 - sh^2 = 1 and c^2 + s^2 = 1 gives, with
D = mu j - sigma^2 >= 0,

    det = -2 [ (1 + D u^4) + (1 - D u^4) c ch + mu u (c sh - s ch) - j u^3 (s ch + c sh)
               - 2 sigma u^2 s sh ],

which for sigma = 0 is the classical tip mass + rotary inertia equation.  :func:`determinant`
divides the bracket by cosh u (tanh u and sech u = 2 e^-u / (1 + e^-2u)) and by a positive
polynomial in u: no cancellation, no overflow at any u, and positive scalings do not move
the roots.

Checked in ``tests/test_model_reference.py`` against the textbook cantilever roots and the
tabulated point-mass values.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "determinant",
    "determinant_rows",
    "exact_frequencies_hz",
    "exact_roots",
    "find_roots",
    "link_tip_matrix",
    "point_mass_roots",
]


def _trig_hyp(u: float) -> tuple[float, float, float, float]:
    """cos u / cosh u, sin u / cosh u, tanh u, sech u without overflow."""
    e = math.exp(-u)
    sech = 2.0 * e / (1.0 + e * e)
    return math.cos(u) * sech, math.sin(u) * sech, math.tanh(u), sech


def determinant_rows(u: float, mu: float, sigma: float, j: float) -> float:
    """Determinant of the two boundary-condition rows (divided by cosh u each); u < ~25 only."""
    c, s, th, _ = _trig_hyp(u)
    W = (1.0 - c, th - s)  # (w(L) coefficients of A, B) / cosh
    T = (th + s, 1.0 - c)  # (L w'(L) / u) / cosh
    r1 = [(1.0 + c) - u**2 * sigma * W[0] - u**3 * j * T[0],
          (th + s) - u**2 * sigma * W[1] - u**3 * j * T[1]]
    r2 = [-(th - s) - u * mu * W[0] - u**2 * sigma * T[0],
          -(1.0 + c) - u * mu * W[1] - u**2 * sigma * T[1]]
    return r1[0] * r2[1] - r1[1] * r2[0]


def determinant(u: float, mu: float, sigma: float, j: float) -> float:
    """Well-scaled frequency function at u = b L (dimensionless tip inertia mu, sigma, j).

    Equal to -determinant_rows * cosh(u) / (2 * norm) with norm a positive polynomial in u.
    """
    sech = _trig_hyp(u)[3]
    c, s, th = math.cos(u), math.sin(u), math.tanh(u)
    D = mu * j - sigma * sigma
    u2 = u * u
    val = ((1.0 + D * u2 * u2) * sech + (1.0 - D * u2 * u2) * c + mu * u * (c * th - s)
           - j * u2 * u * (s + c * th) - 2.0 * sigma * u2 * s * th)
    return val / (1.0 + mu * u + 2.0 * abs(sigma) * u2 + j * u2 * u + D * u2 * u2)


def find_roots(f, k: int, u_max: float = 200.0, step: float = 2e-3) -> list[float]:
    """First k sign changes of f on (0, u_max], each refined by brentq.

    The scan step must be smaller than the gap between roots: the roots of the beam equation
    are simple and, beyond the first few, about pi apart; 2e-3 resolves any tip body of
    practical size.
    """
    out: list[float] = []
    u0 = 1e-6
    f0 = f(u0)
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


def exact_roots(k: int, mu: float = 0.0, sigma: float = 0.0, j: float = 0.0) -> list[float]:
    """First k roots u = b L of the frequency equation for dimensionless tip inertia.

    mu = m / (rho L), sigma = S / (rho L^2), j = J / (rho L^3); [[mu, sigma], [sigma, j]] must
    be positive semi-definite.
    """
    if mu < 0 or j < 0 or sigma * sigma > mu * j * (1 + 1e-12) + 1e-300:
        raise ValueError("tip inertia matrix must be positive semi-definite")
    return find_roots(lambda u: determinant(u, mu, sigma, j), k)


def point_mass_roots(k: int, mu: float) -> list[float]:
    """Roots of the classical tip-mass equation (Blevins), a second, independent form:

    1 + cos u cosh u + mu u (cos u sinh u - sin u cosh u) = 0, divided by cosh u.
    """
    def f(u):
        sech = _trig_hyp(u)[3]
        return sech + math.cos(u) + mu * u * (math.cos(u) * math.tanh(u) - math.sin(u))

    return find_roots(f, k)


def exact_frequencies_hz(EI: float, rho: float, L: float, tip: np.ndarray, k: int) -> np.ndarray:
    """First k natural frequencies (Hz) of the clamped beam with 2x2 tip inertia ``tip``.

    ``tip`` acts on (w(L), w'(L)): [[m, S], [S, J]] in kg, kg m, kg m^2.
    """
    tip = np.asarray(tip, dtype=float)
    mu = tip[0, 0] / (rho * L)
    sigma = 0.5 * (tip[0, 1] + tip[1, 0]) / (rho * L**2)
    j = tip[1, 1] / (rho * L**3)
    u = np.array(exact_roots(k, mu, sigma, j))
    return u**2 * math.sqrt(EI / (rho * L**4)) / (2 * math.pi)


def link_tip_matrix(m: float, c: float, J_c: float, q0: float, joint: str) -> np.ndarray:
    """Tip inertia matrix on (w(L), w'(L)) of one rigid link at angle q0 to the tip tangent.

    Linearised kinematics: link angle phi = w'(L) + q_r, COM velocity
    v = (0, wd_L) + c phid (-sin q0, cos q0), so T = 1/2 m wd_L^2 + m c cos q0 wd_L phid
    + 1/2 (m c^2 + J_c) phid^2.

    joint = 'locked': phid = w'(L)' gives [[m, m c cos q0], [m c cos q0, m c^2 + J_c]].
    joint = 'free'  : phi is an independent coordinate without stiffness; its equation
    m c cos q0 wdd_L + (m c^2 + J_c) phidd = 0 eliminates it and leaves a pure tip mass
    m - (m c cos q0)^2 / (m c^2 + J_c), no rotary term.
    """
    Jo = m * c * c + J_c
    S = m * c * math.cos(q0)
    if joint == "locked":
        return np.array([[m, S], [S, Jo]])
    if joint == "free":
        if Jo <= 0:
            raise ValueError("a free joint needs m c^2 + J_c > 0")
        return np.array([[m - S * S / Jo, 0.0], [0.0, 0.0]])
    raise ValueError(f"joint must be 'locked' or 'free' (got {joint!r})")
