"""Locked-joint modes and modal damping: the one place they are computed.

With the micro joints locked the beam's coordinates vibrate as ``M_ff qdd_f + K_ff q_f = 0``
(``M_ff`` from the mass matrix at the arm's angles).  Its modes set the rig's damping
convention (``beam.damping_ratio`` is the ratio of every locked mode at q = 0, what a user
measures with the arm held still; docs/decisions.md D5), the coupling law's modal
coordinates and the locked-joint rows of :func:`fsms.linear.modes`.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

__all__ = ["locked_modes", "modal_damping", "undamped_modes"]


def undamped_modes(K: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(omega rad/s ascending, Phi) of ``K phi = omega^2 M phi``; Phi^T M Phi = I."""
    from scipy.linalg import eigh

    lam, phi = eigh(K, M)
    return np.sqrt(np.clip(lam, 0.0, None)), phi


def locked_modes(model, q_home=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(omega, Phi, M_ff) of the beam with the arm locked at joint angles ``q_home`` (rad);
    Phi^T M_ff Phi = I."""
    q = np.concatenate([np.atleast_1d(np.asarray(q_home, float)), np.zeros(model.n_modes)])
    nl = model.n_links
    M_ff = model.mass_matrix(q)[nl:, nl:]
    omega, phi = undamped_modes(np.asarray(model.K)[nl:, nl:], M_ff)
    return omega, phi, M_ff


def modal_damping(model, zeta) -> np.ndarray:
    """Viscous damping matrix D giving the ratios ``zeta`` (one number, or one per mode in
    order of frequency) to the modes of the beam with the micro joints locked at q = 0 --
    the convention of ``beam.damping_ratio`` (docs/decisions.md D5), so ``damping=0.02``
    equals a rig file with ``damping_ratio = 0.02``.  Lumped formulation: its one mode."""
    nl, nm = model.n_links, model.n_modes
    z = np.atleast_1d(np.asarray(zeta, dtype=float))
    if z.size == 1:
        z = np.full(nm, float(z[0]))
    if z.shape != (nm,):
        raise InputError(f"damping has the wrong size; expected 1 or {nm} ratios, got {z.size}")
    if not np.all(np.isfinite(z)) or np.any(z < 0):
        raise InputError("damping ratios must be finite and >= 0")
    D = np.zeros((model.n, model.n))
    p = model.params
    if p.model.formulation == "lumped":
        D[1, 1] = 2.0 * z[0] * math.sqrt(p.lumped.K_ff * p.lumped.M_ff)
        return D
    omega, phi, M_ff = locked_modes(model, np.zeros(nl))
    mp = M_ff @ phi
    D[nl:, nl:] = mp @ np.diag(2.0 * z * omega) @ mp.T
    return D
