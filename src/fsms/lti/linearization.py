"""Linearization about a rest configuration and the linear modes of an FSMS.

About ``(q0, qd = 0)`` with the base at rest the velocity terms vanish to first order and
there is no potential besides the beam's strain energy, so the linear model is
``M(q0) dqdd + D dqd + K dq = B du``.  Joints are either ``free`` (no stiffness: they add
zero-frequency rigid-body modes, which are dropped) or ``locked`` (their rows and columns
removed).

With ``spin`` (rad/s, formulation ``full``) the linearization is about the steady state in
the frame turning with the macro slew at that constant rate: the beam deflected under the
links' centrifugal loads (:func:`steady_state`, joints held at q0), base forcing
differentiated there, ``M dqdd + (D + G) dqd + (K - df_base/dq) dq = B du`` with the
gyroscopic matrix G = -df_base/dqd.  Frequencies are those seen in the turning frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig

from ..errors import InputError
from ..model.compile import NumericModel
from ..model.damping import undamped_modes
from ..names import rate_name

__all__ = ["JOINT_CONDITIONS", "LinearModel", "Modes", "check_q0", "linearize", "modes",
           "spin_base", "steady_state"]

JOINT_CONDITIONS = ("free", "locked")
_RIGID_TOL = 1e-6  # rad/s: below this a mode counts as rigid-body
_SPIN_ZETA_TOL = 1e-8  # damping ratios below this about a spinning state are zero


def _ro(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class LinearModel:
    """Second-order linear model ``M xdd + D xd + K x = B u`` about ``q0``.

    ``spin`` (rad/s) is the constant slew rate of the turning frame it is written in; then
    D holds the gyroscopic terms too and ``q0`` is the steady state (beam deflected).
    """

    dofs: tuple[str, ...]
    q0: np.ndarray
    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray
    joints: str
    spin: float = 0.0

    def state_space(self):
        """First-order matrices (A, B) for x = [q, qd]."""
        n = len(self.dofs)
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.D]])
        Bs = np.vstack([np.zeros_like(self.B), Minv @ self.B])
        return A, Bs

    def to_control(self):
        """python-control ``StateSpace`` of x = [q, qd] (inputs: the joint torques)."""
        import control

        A, Bs = self.state_space()
        n = len(self.dofs)
        return control.ss(A, Bs, np.eye(2 * n), np.zeros((2 * n, Bs.shape[1])),
                          states=list(self.dofs) + [rate_name(d) for d in self.dofs],
                          outputs=list(self.dofs) + [rate_name(d) for d in self.dofs],
                          inputs=[f"torque_{j + 1}" for j in range(Bs.shape[1])])

    def to_dict(self) -> dict:
        return {"dofs": list(self.dofs), "q0": self.q0.tolist(), "M": self.M.tolist(),
                "D": self.D.tolist(), "K": self.K.tolist(), "B": self.B.tolist(),
                "joints": self.joints, "spin": self.spin}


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

    def to_dict(self) -> dict:
        return {"dofs": list(self.dofs), "omega": self.omega.tolist(),
                "f_hz": self.frequencies_hz.tolist(),
                "damping_ratios": self.damping_ratios.tolist(), "shapes": self.shapes.tolist()}


def check_q0(model: NumericModel, q0) -> np.ndarray:
    """All coordinates of a configuration: ``q0`` is None (all zero), the joint angles (rad,
    beam undeformed) or every coordinate; anything else is an :class:`InputError`."""
    n_l = model.n_links
    if q0 is None:
        q0 = np.zeros(model.n)
    q0 = np.atleast_1d(np.asarray(q0, dtype=float))
    if q0.size == n_l:  # only the joint angles given: beam undeformed
        q0 = np.concatenate([q0, np.zeros(model.n_modes)])
    if q0.shape != (model.n,):
        raise InputError(f"q0 has the wrong size; expected {n_l} joint angles or {model.n} "
                         f"coordinates, got {q0.size}")
    if not np.all(np.isfinite(q0)):
        raise InputError("q0 must be finite")
    return q0


def _check_spin(model: NumericModel, spin) -> float:
    try:
        w = float(spin)
    except (TypeError, ValueError):
        raise InputError(f"spin must be a number in rad/s (got {spin!r})") from None
    if not np.isfinite(w):
        raise InputError(f"spin must be finite (got {w})")
    if w != 0.0 and not model.has_base_motion:
        raise InputError(f"spin needs formulation 'full' (the {model.spec.formulation} "
                         "formulation has no macro-manipulator motion)")
    return w


def spin_base(model: NumericModel, spin: float) -> np.ndarray:
    """Base state (r, rdot, rddot, thdot, thddot) of a steady slew at ``spin`` rad/s."""
    base = np.array(model.base_at_rest)
    base[3] = spin
    return base


def steady_state(model: NumericModel, q0=None, spin: float = 0.0, *,
                 tol: float = 1e-13) -> tuple[np.ndarray, np.ndarray]:
    """Steady state in the frame turning at the constant slew rate ``spin`` (rad/s).

    The joints are held at the angles of ``q0`` and the beam settles under the centrifugal
    loads: K_ff q_f = f_base(q, 0, base) on the modal rows, solved by Newton's method.
    Returns ``(q, u0)``: all coordinates and the joint torques (N m) that hold the joints.
    """
    q = check_q0(model, q0).copy()
    spin = _check_spin(model, spin)
    nl, n = model.n_links, model.n
    if spin == 0.0:
        return q, np.zeros(nl)
    base = spin_base(model, spin)
    zero = np.zeros(n)
    K = np.asarray(model.K)

    def residual(qv):
        return model.base_forcing(qv, zero, base) - K @ qv

    f = slice(nl, n)
    scale = max(1.0, float(np.max(np.abs(np.diag(K)[f]))))
    for _ in range(50):
        r = residual(q)
        J = _jacobian(lambda x: residual(x)[f], q, range(nl, n))
        dq = np.linalg.solve(J, -r[f])
        q[f] += dq
        if np.max(np.abs(dq)) <= tol * max(1.0, model.params.beam.length):
            return q, -residual(q)[:nl] / np.diag(np.asarray(model.B))[:nl]
    raise InputError(f"no steady state at spin {spin:g} rad/s: the beam diverges "
                     f"(last residual {np.max(np.abs(residual(q)[f])) / scale:.3g})")


def _jacobian(fun, x0: np.ndarray, cols, step: float = 1e-6) -> np.ndarray:
    """Central differences of ``fun`` with respect to the entries ``cols`` of x0."""
    cols = list(cols)
    f0 = np.asarray(fun(x0))
    J = np.empty((f0.size, len(cols)))
    for k, j in enumerate(cols):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += step
        xm[j] -= step
        J[:, k] = (np.asarray(fun(xp)) - np.asarray(fun(xm))) / (2 * step)
    return J


def linearize(model: NumericModel, q0=None, joints: str = "free", *,
              spin: float = 0.0) -> LinearModel:
    """Linear model about ``(q0, qd = 0)``; ``q0`` is the joint angles (rad) or all of q.

    ``spin`` (rad/s): about the steady state in the frame turning at that constant slew
    rate instead (module docstring); its ``q0`` is the deflected steady state.
    """
    if joints not in JOINT_CONDITIONS:
        raise InputError(f"joints must be one of {', '.join(JOINT_CONDITIONS)} (got {joints!r})")
    q0 = check_q0(model, q0)
    spin = _check_spin(model, spin)
    if spin != 0.0:
        q0, _ = steady_state(model, q0, spin)
    M, D, K, B = model.mass_matrix(q0), np.array(model.D), np.array(model.K), np.array(model.B)
    if spin != 0.0:
        base = spin_base(model, spin)
        n = model.n
        zero = np.zeros(n)
        # h(q, qd) is quadratic in qd: no first-order part at qd = 0
        K = K - _jacobian(lambda x: model.base_forcing(x, zero, base), q0, range(n))
        D = D - _jacobian(lambda v: model.base_forcing(q0, v, base), zero, range(n))
    keep = list(range(model.n)) if joints == "free" else list(range(model.n_links, model.n))
    ix = np.ix_(keep, keep)
    return LinearModel(tuple(model.dofs[i] for i in keep), _ro(q0), _ro(M[ix]), _ro(D[ix]),
                       _ro(K[ix]), _ro(B[keep, :]), joints, spin)


def modes(model: NumericModel, q0=None, joints: str = "free", *, spin: float = 0.0) -> Modes:
    """Natural frequencies and damping ratios about ``q0``, rigid-body modes dropped.

    ``spin`` (rad/s): about the steady state at that constant slew rate, frequencies in the
    turning frame (see :func:`linearize`); a negative damping ratio means the steady state
    is unstable.
    """
    lin = linearize(model, q0, joints, spin=spin)
    n = len(lin.dofs)
    # spinning: stiffness may be negative (divergence), so not the symmetric eigenproblem
    if not np.any(lin.D) and lin.spin == 0.0:
        omega, vec = undamped_modes(lin.K, lin.M)  # locked: the beam's locked modes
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
    if lin.spin:  # central-difference linearization: its round-off is not damping
        zeta = np.where(np.abs(zeta) < _SPIN_ZETA_TOL, 0.0, zeta)
    flexible = omega > _RIGID_TOL * max(1.0, float(np.max(omega, initial=0.0)))
    omega, zeta, vec = omega[flexible], zeta[flexible], vec[:, flexible]
    scale = np.max(np.abs(vec), axis=0)
    vec = vec / np.where(scale > 0, scale, 1.0)
    return Modes(_ro(omega), _ro(zeta), _ro(vec), lin.dofs)
