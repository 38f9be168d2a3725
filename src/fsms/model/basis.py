"""Admissible functions for the clamped beam and the beam constants they give.

Every basis is a set of N functions psi_i(xi) of the dimensionless position xi = x / L_f
that satisfy the geometric boundary conditions of the clamp, psi(0) = psi'(0) = 0.  The
elastic deflection is w(x, t) = sum_i psi_i(x / L_f) q_fi(t), so the modal coordinates q_f
are in metres.

- ``junkins``: the paper's eq. 3, psi_i = 1 - cos(i pi xi) + (-1)^(i+1) (i pi xi)^2 / 2.
  Every function has zero curvature at the tip, which is wrong once the tip carries a body
  with rotary inertia, so it converges slowly there (see docs/convergence.md).
- ``clamped-free``: the cantilever eigenfunctions, normalised to int psi^2 dxi = 1.  They
  also have zero tip moment and shear.
- ``polynomial`` (default): the polynomials xi^2 .. xi^(N+1), orthogonalised as the Ritz
  modes of the bare cantilever in that space (mass-orthonormal, stiffness-diagonal), so they
  stay well conditioned up to N = 12 and, having nonzero tip curvature and shear, converge
  fast with a tip body.

Beam integrals are computed by Gauss-Legendre quadrature (exact for the polynomial basis,
to machine precision for the trigonometric and hyperbolic ones).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, lru_cache

import numpy as np
from numpy.polynomial import Legendre

from ..errors import InputError
from ..params import BASES, MAX_MODES, Beam

__all__ = ["BeamConstants", "beam_constants", "clamped_free_roots", "shapes"]

_QUAD_POINTS = 240


@lru_cache(maxsize=8)
def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1], cached.  scipy's roots_legendre rather than
    numpy's leggauss, which solves a dense n x n eigenproblem whose threaded BLAS call can
    take 0.5 s on a loaded machine (docs/bench-derive.md)."""
    from scipy.special import roots_legendre

    x, w = roots_legendre(n)
    x, w = 0.5 * (x + 1), 0.5 * w
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


@cache
def clamped_free_roots(n: int) -> tuple[float, ...]:
    """First ``n`` roots beta_i L of cos(b) cosh(b) = -1 (cantilever eigenvalues)."""
    from scipy.optimize import brentq  # scipy.optimize is slow to import; only derives need it

    f = lambda b: np.cos(b) + 1.0 / np.cosh(b)  # noqa: E731 - same roots, no overflow
    # the i-th root lies between (i - 1) pi and i pi
    return tuple(brentq(f, (i - 1) * np.pi, i * np.pi, xtol=1e-15, rtol=1e-15)
                 for i in range(1, n + 1))


def _clamped_free(xi: np.ndarray, n: int, deriv: int) -> np.ndarray:
    out = np.empty((n, xi.size))
    for k, b in enumerate(clamped_free_roots(n)):
        # phi = cosh(bx) - cos(bx) - s (sinh(bx) - sin(bx)), with s = (cosh b + cos b) /
        # (sinh b + sin b).  cosh - s sinh is written with exponentials and an accurately
        # computed (1 - s) so that high modes keep full precision.
        den = np.sinh(b) + np.sin(b)
        one_minus_s = (-np.exp(-b) + np.sin(b) - np.cos(b)) / den
        one_plus_s = 2.0 - one_minus_s
        s = 1.0 - one_minus_s
        y = b * xi
        ep, em = np.exp(y), np.exp(-y)
        # derivative k of e^y is b^k e^y, of e^-y is (-b)^k e^-y
        hyper = 0.5 * (one_minus_s * ep * b**deriv + one_plus_s * em * (-b) ** deriv)
        c, si = np.cos(y), np.sin(y)
        trig = [(-c + s * si), (b * si + s * b * c), (b**2 * c - s * b**2 * si)][deriv]
        out[k] = hyper + trig
    return out


def _junkins(xi: np.ndarray, n: int, deriv: int) -> np.ndarray:
    out = np.empty((n, xi.size))
    for k in range(n):
        i = k + 1
        a = i * np.pi
        sign = (-1.0) ** (i + 1)
        if deriv == 0:
            out[k] = 1 - np.cos(a * xi) + 0.5 * sign * (a * xi) ** 2
        elif deriv == 1:
            out[k] = a * np.sin(a * xi) + sign * a**2 * xi
        else:
            out[k] = a**2 * np.cos(a * xi) + sign * a**2
    return out


@cache
def _polynomial_series(n: int) -> tuple[tuple[Legendre, ...], ...]:
    """Legendre series (domain [0, 1]) of psi, psi', psi'' for the orthogonalised basis."""
    # Raw functions g_k with g_k'' = sqrt(2k+1) P_k(2xi - 1): their stiffness Gram matrix is
    # the identity, so the bare-beam Ritz problem is the symmetric eigenproblem of the mass
    # Gram matrix G (eigenvalues 1 / lambda_k), which is well conditioned.
    raw = [np.sqrt(2 * k + 1) * Legendre.basis(k, domain=[0, 1]).integ(2, lbnd=0)
           for k in range(n)]
    x, w = _gauss(n + 4)
    vals = np.array([g(x) for g in raw])
    gram = (vals * w) @ vals.T
    inv_lam, vec = np.linalg.eigh(gram)
    order = np.argsort(inv_lam)[::-1]  # lowest frequency first
    vec = vec[:, order] / np.sqrt(inv_lam[order])  # mass-normalise: v^T G v = 1
    psi = []
    for k in range(n):
        series = sum((vec[j, k] * raw[j] for j in range(n)), Legendre([0.0], domain=[0, 1]))
        if series(1.0) < 0:
            series = -series
        psi.append(series)
    return tuple(psi), tuple(p.deriv(1) for p in psi), tuple(p.deriv(2) for p in psi)


def _polynomial(xi: np.ndarray, n: int, deriv: int) -> np.ndarray:
    series = _polynomial_series(n)[deriv]
    return np.array([s(xi) for s in series])


_EVALUATORS = {"junkins": _junkins, "clamped-free": _clamped_free, "polynomial": _polynomial}


def shapes(basis: str, n: int, xi: np.ndarray | float, deriv: int = 0) -> np.ndarray:
    """Values of d^k psi_i / d xi^k at dimensionless positions ``xi``; shape (n, len(xi)).

    Derivatives are with respect to xi = x / L_f (divide by L_f**deriv for x).
    """
    if basis not in _EVALUATORS:
        raise InputError(f"unknown basis {basis!r}; expected one of {', '.join(BASES)}")
    if not 1 <= n <= MAX_MODES:
        raise InputError(f"number of modes must be between 1 and {MAX_MODES} (got {n})")
    if deriv not in (0, 1, 2):
        raise InputError(f"deriv must be 0, 1 or 2 (got {deriv})")
    xi = np.atleast_1d(np.asarray(xi, dtype=float))
    return _EVALUATORS[basis](xi, n, deriv)


@dataclass(frozen=True)
class BeamConstants:
    """Integrals and point values of the assumed modes for one beam (SI units).

    Attributes
    ----------
    mass : (N, N) array, kg
        rho * int psi_i psi_j dx.
    stiffness : (N, N) array, N/m
        EI * int psi_i'' psi_j'' dx.
    first_moment : (N,) array, kg
        rho * int psi_i dx (base slew and radial forcing).
    second_moment : (N,) array, kg m
        rho * int x psi_i dx.
    psi_tip, slope_tip : (N,) arrays
        psi_i(L_f) (dimensionless) and psi_i'(L_f) (1/m).
    curvature_gauge : (N,) array, 1/m^2
        psi_i''(x_g) at the gauge position.
    shortening_tip : (N, N) array, 1/m
        int psi_i' psi_j' dx: the tip's axial shortening is u(L_f) = -q_f.G.q_f / 2.
    shortening_mass, shortening_moment : (N, N) arrays, kg/m and kg
        rho int G(x) dx = rho int (L_f - x) psi_i' psi_j' dx and
        rho int x G(x) dx = rho int (L_f^2 - x^2) / 2 psi_i' psi_j' dx, with
        G(x) = int_0^x psi_i' psi_j': the beam's axial shortening weighted by its mass
        (geometric stiffening under base motion, decision D6).
    shortening_modal : (N, N, N) array, kg
        H[k, i, j] = rho int psi_k(x) G_ij(x) dx: rho int psi_k u dx = -q_f.H[k].q_f / 2,
        the beam's shortening seen by its own transverse inertia (the Coriolis and
        tangential terms of base motion, third order in the deflection).
    """

    mass: np.ndarray
    stiffness: np.ndarray
    first_moment: np.ndarray
    second_moment: np.ndarray
    psi_tip: np.ndarray
    slope_tip: np.ndarray
    curvature_gauge: np.ndarray
    shortening_tip: np.ndarray
    shortening_mass: np.ndarray
    shortening_moment: np.ndarray
    shortening_modal: np.ndarray


def _tail_integrals(basis: str, n: int, xi: np.ndarray) -> np.ndarray:
    """int_xi^1 psi_k dxi' at the nodes xi (Gauss-Legendre on every tail), shape (n, len(xi))."""
    t, wt = _gauss(40)
    pts = xi[:, None] + (1.0 - xi)[:, None] * t[None, :]
    vals = shapes(basis, n, pts.ravel(), 0).reshape(n, *pts.shape)
    return (vals @ wt) * (1.0 - xi)[None, :]


def beam_constants(beam: Beam, basis: str, n: int) -> BeamConstants:
    """Compute :class:`BeamConstants` for ``n`` functions of ``basis`` on ``beam``."""
    L = beam.length
    xi, w = _gauss(_QUAD_POINTS)
    p0, p1, p2 = (shapes(basis, n, xi, k) for k in range(3))
    rho = beam.mass_per_length
    mass = rho * L * (p0 * w) @ p0.T
    stiff = beam.EI / L**3 * (p2 * w) @ p2.T
    sym = lambda a: 0.5 * (a + a.T)  # noqa: E731
    # slope products psi_i' psi_j' dx = p1_i p1_j dxi / L, weighted by 1, (L - x), (L^2 - x^2)/2
    short_tip = (p1 * w) @ p1.T / L
    short_mass = rho * ((p1 * (w * (1.0 - xi))) @ p1.T)
    short_moment = rho * L * ((p1 * (w * 0.5 * (1.0 - xi**2))) @ p1.T)
    # H[k, i, j] = rho int_0^L psi_k(x) int_0^x psi_i' psi_j' ds dx
    #            = rho int_0^L psi_i'(s) psi_j'(s) int_s^L psi_k dx ds
    tail = _tail_integrals(basis, n, xi)  # int_xi^1 psi_k dxi'
    short_modal = rho * np.einsum("kg,ig,jg,g->kij", tail, p1, p1, w)
    short_modal = 0.5 * (short_modal + short_modal.transpose(0, 2, 1))
    consts = BeamConstants(
        mass=0.5 * (mass + mass.T),
        stiffness=0.5 * (stiff + stiff.T),
        first_moment=rho * L * p0 @ w,
        second_moment=rho * L**2 * (p0 * xi) @ w,
        psi_tip=shapes(basis, n, 1.0, 0)[:, 0],
        slope_tip=shapes(basis, n, 1.0, 1)[:, 0] / L,
        curvature_gauge=shapes(basis, n, beam.gauge_position / L, 2)[:, 0] / L**2,
        shortening_tip=sym(short_tip),
        shortening_mass=sym(short_mass),
        shortening_moment=sym(short_moment),
        shortening_modal=short_modal,
    )
    for a in vars(consts).values():
        a.setflags(write=False)
    return consts
