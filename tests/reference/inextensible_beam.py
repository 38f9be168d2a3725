"""Reduced model of a spinning inextensible beam with a locked tip link, linearised numerically.

An independent check of how much of the deflection's higher order fsms's ``full``
formulation needs about a steadily turning, statically bent state (issue 21, joint at pi/2).
The beam is clamped at radius r on a frame turning at the constant rate Omega; its
material point s is at (r + s + u(s), w(s)) in that frame, with w = sum psi_i q_i in the
same admissible functions as fsms (:func:`fsms.model.basis.shapes`: inputs, not what is
under test).  The link is a rigid body pinned to the tip at the angle ``joint`` to the tip
section (locked), centre of mass at c, central inertia J.

Kinematics, ``order``:

- ``"exact"``: inextensible, u(s) = int_0^s (sqrt(1 - w'^2) - 1), the tip section turned
  by asin w'(L), curvature w'' / sqrt(1 - w'^2);
- ``"second"``: the truncation fsms uses, u(s) = -1/2 int_0^s w'^2, the tip turned by
  w'(L), curvature w''.

With ``beam_first_order`` the beam's own shortening enters its energy only through the
terms that give first-order equations (its centrifugal energy Omega^2 int rho (r + s) u;
no u^2, no axial inertia, no cubic Coriolis terms), as in fsms; the link's share is kept
whole in either case.

Nothing is derived symbolically: the Lagrangian L = T2 + T1 + T0 - V is evaluated by
Gauss quadrature (the cumulative integral u(s) by Legendre spectral integration at the same
nodes), its first derivatives by complex steps, and the linearisation about the steady
state (found by Newton's method on dL/dq = 0) is

    M dq'' + (B - B^T) dq' + K dq = 0,   M = d2T2/dq'2,  B = d b / dq,  K = -d2(T0 - V)/dq2,

with T1 = q'.b(q), b = Omega int (X dY/dq - Y dX/dq) dm (+ J Omega dphi/dq for the link).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre
from scipy.linalg import eig

__all__ = ["SpinningBeam", "from_params"]

_STEP = 1e-20  # complex step
_FD = 1e-6  # central differences of complex-step derivatives (q in metres)


class SpinningBeam:
    """Beam (length L, EI, rho) in ``n_modes`` functions of ``basis`` with a locked tip link."""

    def __init__(self, L, EI, rho, link, basis="polynomial", n_modes=4, *, joint=0.0,
                 r=0.0, order="exact", beam_first_order=False, n_gauss=48):
        from fsms.model.basis import shapes

        if order not in ("exact", "second"):
            raise ValueError(f"order must be 'exact' or 'second' (got {order!r})")
        self.L, self.EI, self.rho, self.r = L, EI, rho, r
        self.m, self.c, self.J = link  # mass, centre of mass from the joint, central inertia
        self.joint, self.order, self.beam_first_order = joint, order, beam_first_order
        self.n = n_modes
        xg, wg = legendre.leggauss(n_gauss)
        xi = (xg + 1) / 2
        self.s, self.w = xi * L, wg / 2 * L
        self.P0, self.P1, self.P2 = (shapes(basis, n_modes, xi, k) / L**k for k in range(3))
        self.P0L = shapes(basis, n_modes, 1.0, 0)[:, 0]
        self.P1L = shapes(basis, n_modes, 1.0, 1)[:, 0] / L
        # spectral integration at the nodes: f -> Legendre coefficients -> int_0^s
        Vinv = np.linalg.inv(legendre.legvander(xg, n_gauss - 1))
        ints = [legendre.legint(np.eye(n_gauss)[k], lbnd=-1) for k in range(n_gauss)]
        self.S = np.array([legendre.legval(xg, ck) for ck in ints]).T * L / 2 @ Vinv
        self.S_L = np.array([legendre.legval(1.0, ck) for ck in ints]) * L / 2 @ Vinv

    # ------------------------------------------------------------------ kinematics
    def _kinematics(self, q):
        w, wp, wpp = q @ self.P0, q @ self.P1, q @ self.P2
        wL, sL = q @ self.P0L, q @ self.P1L
        if self.order == "exact":
            f = np.sqrt(1 - wp**2) - 1
            tip_angle = np.arcsin(sL)
            kappa2 = wpp**2 / (1 - wp**2)
        else:
            f = -wp**2 / 2
            tip_angle = sL
            kappa2 = wpp**2
        u, uL = self.S @ f, self.S_L @ f
        phi = tip_angle + self.joint
        X, Y = self.r + self.s + u, w
        Xc = self.r + self.L + uL + self.c * np.cos(phi)
        Yc = wL + self.c * np.sin(phi)
        return X, Y, Xc, Yc, phi, kappa2, u

    def _d(self, fun, q):
        """Complex-step derivatives: out[i] = d fun / d q_i (fun returns a tuple)."""
        out = []
        for i in range(self.n):
            dq = np.zeros(self.n, complex)
            dq[i] = 1j * _STEP
            out.append([np.imag(a) / _STEP for a in fun(q + dq)])
        return out

    def _potential(self, q, W):
        """T0 - V: centrifugal energy minus strain energy."""
        X, Y, Xc, Yc, _, kappa2, u = self._kinematics(q)
        if self.beam_first_order:
            x0 = self.r + self.s
            beam = self.w @ (self.rho * (x0**2 + 2 * x0 * u + Y**2))
        else:
            beam = self.w @ (self.rho * (X**2 + Y**2))
        return 0.5 * W**2 * (beam + self.m * (Xc**2 + Yc**2)) - 0.5 * self.EI * self.w @ kappa2

    def _gradient(self, q, W):
        return np.array([d[0] for d in self._d(lambda z: (self._potential(z, W),), q)])

    def _gyro(self, q, W):
        """b(q) of T1 = q'.b."""
        D = self._d(lambda z: self._kinematics(z)[:5], q)
        X, Y, Xc, Yc, _, _, _ = self._kinematics(q)
        if self.beam_first_order:
            X, Yb = self.r + self.s, 0.0
        else:
            Yb = Y
        return np.array([W * (self.rho * self.w @ (X * D[i][1] - Yb * D[i][0])
                              + self.m * (Xc * D[i][3] - Yc * D[i][2]) + self.J * D[i][4])
                         for i in range(self.n)])

    def _mass(self, q):
        D = self._d(lambda z: self._kinematics(z)[:5], q)
        ax = 0.0 if self.beam_first_order else 1.0
        return np.array([[self.rho * self.w @ (ax * D[i][0] * D[j][0] + D[i][1] * D[j][1])
                          + self.m * (D[i][2] * D[j][2] + D[i][3] * D[j][3])
                          + self.J * D[i][4] * D[j][4]
                          for j in range(self.n)] for i in range(self.n)])

    def _jac(self, fun, q):
        return np.array([(fun(q + _FD * e) - fun(q - _FD * e)) / (2 * _FD)
                         for e in np.eye(self.n)]).T  # [i, j] = d fun_i / d q_j

    # ------------------------------------------------------------------ results
    def steady_state(self, W: float, tol: float = 1e-14) -> np.ndarray:
        q = np.zeros(self.n)
        for _ in range(60):
            dq = np.linalg.solve(self._jac(lambda z: self._gradient(z, W), q),
                                 -self._gradient(q, W))
            q = q + dq
            if np.max(np.abs(dq)) < tol:
                return q
        raise RuntimeError("steady state: Newton did not converge")

    def tip_slope(self, W: float) -> float:
        return float(self.steady_state(W) @ self.P1L)

    def first_frequency(self, W: float) -> float:
        """Lowest oscillation frequency (rad/s) in the turning frame; raises if unstable."""
        q = self.steady_state(W)
        M = self._mass(q)
        K = -self._jac(lambda z: self._gradient(z, W), q)
        B = self._jac(lambda z: self._gyro(z, W), q)
        n = self.n
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(M, 0.5 * (K + K.T)), -np.linalg.solve(M, B - B.T)]])
        lam = eig(A, right=False)
        scale = np.max(np.abs(lam))
        if np.max(lam.real) > 1e-7 * scale:
            raise RuntimeError(f"unstable steady state at {W} rad/s")
        return float(np.min(np.abs(lam.imag[lam.imag > 1e-9 * scale])))


def from_params(params, **kw) -> SpinningBeam:
    """The reduced model of a 1-link rig (joint angle, order... as keywords)."""
    b, lk = params.beam, params.links[0]
    kw.setdefault("r", params.macro.radius)
    return SpinningBeam(b.length, b.EI, b.mass_per_length, (lk.mass, lk.com, lk.inertia),
                        params.model.basis, params.model.modes, **kw)

