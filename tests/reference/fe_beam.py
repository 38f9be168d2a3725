"""Finite-element reference: clamped Euler-Bernoulli beam with a rigid planar link chain at the tip.

Independent of ``fsms``: Hermite cubic beam elements with consistent mass, clamped at x = 0;
the rigid links enter as extra inertia built from their own linearised kinematics.

Kinematics (linearised about the rest state q_f = 0, joint angles q0; the beam tip moves only
transversely, by w_N, and turns by th_N = w'(L)).  Link k's absolute angle is
phi_k = th_N + q_r1 + .. + q_rk with rest value a_k = q0_1 + .. + q0_k.  With
e_perp(a) = (-sin a, cos a), the velocity of link k's centre of mass is

    v_k = (0, wd_N) + sum_{i<k} l_i phid_i e_perp(a_i) + c_k phid_k e_perp(a_k),

and its angular velocity is phid_k.  Writing v_k = Jv_k zd and phid_k = Jw_k zd over the
generalised velocities zd, the added mass matrix is sum_k m_k Jv_k^T Jv_k + J_k Jw_k^T Jw_k.

Joint conditions: 'locked' (all q_r fixed: only th_N drives phi_k) or 'free' (every q_r an extra
degree of freedom with no stiffness; the zero-frequency rigid-body modes are dropped).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

__all__ = ["RigidLink", "beam_matrices", "fe_frequencies_hz", "link_mass_matrix"]


@dataclass(frozen=True)
class RigidLink:
    mass: float
    length: float
    com: float
    inertia: float  # about the centre of mass


def _element(EI: float, rho: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Hermite cubic element on (w1, th1, w2, th2): stiffness and consistent mass."""
    k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h],
                              [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                              [-12, -6 * h, 12, -6 * h],
                              [6 * h, 2 * h * h, -6 * h, 4 * h * h]], dtype=float)
    m = rho * h / 420.0 * np.array([[156, 22 * h, 54, -13 * h],
                                    [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                    [54, 13 * h, 156, -22 * h],
                                    [-13 * h, -3 * h * h, -22 * h, 4 * h * h]], dtype=float)
    return k, m


def beam_matrices(EI: float, rho: float, L: float, n_el: int) -> tuple[np.ndarray, np.ndarray]:
    """Global (K, M) of the clamped beam, clamp DOFs removed; the last two DOFs are (w_N, th_N)."""
    h = L / n_el
    ke, me = _element(EI, rho, h)
    n = 2 * (n_el + 1)
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    for e in range(n_el):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += ke
        M[s, s] += me
    return K[2:, 2:], M[2:, 2:]


def link_mass_matrix(links: Sequence[RigidLink], q0: Sequence[float], joints: str) -> np.ndarray:
    """Added mass on (w_N, th_N[, q_r1 .. q_rn]) of the link chain (see module docstring)."""
    n_l = len(links)
    if len(q0) != n_l:
        raise ValueError("one rest angle per link")
    free = joints == "free"
    if joints not in ("free", "locked"):
        raise ValueError(f"joints must be 'free' or 'locked' (got {joints!r})")
    nz = 2 + (n_l if free else 0)
    # d phid_k / d zd: th_N always, q_r1..q_rk if the joints are free
    Jw = np.zeros((n_l, nz))
    for k in range(n_l):
        Jw[k, 1] = 1.0
        if free:
            Jw[k, 2:2 + k + 1] = 1.0
    a = np.cumsum(np.asarray(q0, dtype=float))
    Madd = np.zeros((nz, nz))
    for k, lk in enumerate(links):
        Jv = np.zeros((2, nz))
        Jv[1, 0] = 1.0  # tip translation, transverse only
        arms = [(links[i].length, a[i], Jw[i]) for i in range(k)] + [(lk.com, a[k], Jw[k])]
        for arm, ang, jw in arms:
            Jv += arm * np.outer([-math.sin(ang), math.cos(ang)], jw)
        Madd += lk.mass * Jv.T @ Jv + lk.inertia * np.outer(Jw[k], Jw[k])
    return Madd


def fe_frequencies_hz(EI: float, rho: float, L: float, links: Sequence[RigidLink],
                      q0: Sequence[float], joints: str, n_el: int = 80,
                      k: int | None = None) -> np.ndarray:
    """Natural frequencies (Hz) of the beam + link chain, rigid-body modes dropped."""
    Kb, Mb = beam_matrices(EI, rho, L, n_el)
    nb = Kb.shape[0]
    Madd = link_mass_matrix(links, q0, joints)
    n = nb + Madd.shape[0] - 2
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    K[:nb, :nb] = Kb
    M[:nb, :nb] = Mb
    idx = [nb - 2, nb - 1] + list(range(nb, n))
    M[np.ix_(idx, idx)] += Madd
    lam = eigh(K, M, eigvals_only=True)
    # one rigid-body mode per free joint (no stiffness on q_r): the lowest eigenvalues, which
    # must be ~0 on the beam's own scale EI / (rho L^4) (round-off grows with n_el^4)
    n_rigid = n - nb
    scale = EI / (rho * L**4)
    if n_rigid and np.max(np.abs(lam[:n_rigid])) > 1e-3 * scale:
        raise RuntimeError(f"expected {n_rigid} rigid-body modes, got eigenvalues {lam[:n_rigid]}")
    lam = lam[n_rigid:]
    f = np.sqrt(lam) / (2 * math.pi)
    return f if k is None else f[:k]
