"""Linearization about a rest configuration and the linear modes of an FSMS.

About ``(q0, qd = 0)`` with the base at rest the velocity terms vanish to first order and
there is no potential besides the beam's strain energy, so the linear model is
``M(q0) dqdd + D dqd + K dq = B du``.  Joints are either ``free`` (no stiffness: they add
zero-frequency rigid-body modes, which are dropped) or ``locked`` (their rows and columns
removed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, eigh

from .model.compile import NumericModel

__all__ = ["JOINT_CONDITIONS", "LinearModel", "Modes", "linearize", "modes"]

JOINT_CONDITIONS = ("free", "locked")
_RIGID_TOL = 1e-6  # rad/s: below this a mode counts as rigid-body


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class LinearModel:
    """Second-order linear model ``M xdd + D xd + K x = B u`` about ``q0``."""

    dofs: tuple[str, ...]
    q0: np.ndarray
    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray
    joints: str

    def state_space(self):
        """First-order matrices (A, B) for x = [q, qd]."""
        n = len(self.dofs)
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.D]])
        Bs = np.vstack([np.zeros_like(self.B), Minv @ self.B])
        return A, Bs


@dataclass(frozen=True)
class Modes:
    """Natural frequencies (rad/s and Hz), damping ratios and mode shapes.

    ``shapes[:, k]`` is mode k over ``dofs``, scaled to unit largest modal-coordinate entry.
    """

    omega: np.ndarray
    damping_ratios: np.ndarray
    shapes: np.ndarray
    dofs: tuple[str, ...]

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)


def _check_q0(model: NumericModel, q0) -> np.ndarray:
    n_l = model.n_links
    if q0 is None:
        q0 = np.zeros(model.n)
    q0 = np.atleast_1d(np.asarray(q0, dtype=float))
    if q0.size == n_l:  # only the joint angles given: beam undeformed
        q0 = np.concatenate([q0, np.zeros(model.n_modes)])
    if q0.shape != (model.n,):
        raise ValueError(f"q0 has the wrong size; expected {n_l} joint angles or {model.n} "
                         f"coordinates, got {q0.size}")
    if not np.all(np.isfinite(q0)):
        raise ValueError("q0 must be finite")
    return q0


def linearize(model: NumericModel, q0=None, joints: str = "free") -> LinearModel:
    """Linear model about ``(q0, qd = 0)``; ``q0`` is the joint angles (rad) or all of q."""
    if joints not in JOINT_CONDITIONS:
        raise ValueError(f"joints must be one of {', '.join(JOINT_CONDITIONS)} (got {joints!r})")
    q0 = _check_q0(model, q0)
    M, D, K, B = model.mass_matrix(q0), np.array(model.D), np.array(model.K), np.array(model.B)
    keep = list(range(model.n)) if joints == "free" else list(range(model.n_links, model.n))
    ix = np.ix_(keep, keep)
    return LinearModel(tuple(model.dofs[i] for i in keep), _ro(q0), _ro(M[ix]), _ro(D[ix]),
                       _ro(K[ix]), _ro(B[keep, :]), joints)


def modes(model: NumericModel, q0=None, joints: str = "free") -> Modes:
    """Natural frequencies and damping ratios about ``q0``, rigid-body modes dropped."""
    lin = linearize(model, q0, joints)
    n = len(lin.dofs)
    if not np.any(lin.D):
        lam, vec = eigh(lin.K, lin.M)
        omega = np.sqrt(np.clip(lam, 0.0, None))
        zeta = np.zeros_like(omega)
    else:
        A, _ = lin.state_space()
        ev, evec = eig(A)
        sel = ev.imag >= 0  # one of each conjugate pair (and real, overdamped roots)
        ev, evec = ev[sel], evec[:n, sel]
        omega = np.abs(ev)
        zeta = np.where(omega > 0, -ev.real / np.where(omega > 0, omega, 1.0), 1.0)
        vec = np.real(evec * np.exp(-1j * np.angle(evec[np.argmax(np.abs(evec), axis=0),
                                                         np.arange(evec.shape[1])])))
        order = np.argsort(omega)
        omega, zeta, vec = omega[order], zeta[order], vec[:, order]
    flexible = omega > _RIGID_TOL * max(1.0, float(np.max(omega, initial=0.0)))
    omega, zeta, vec = omega[flexible], zeta[flexible], vec[:, flexible]
    scale = np.max(np.abs(vec), axis=0)
    vec = vec / np.where(scale > 0, scale, 1.0)
    return Modes(_ro(omega), _ro(zeta), _ro(vec), lin.dofs)
