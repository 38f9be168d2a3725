"""Independent derivation of fsms's geometric stiffening with ``sympy.physics.mechanics``.

The system of ``mechanics_model`` (frames, points, rigid links, LagrangesMethod) with one
change: the beam shortens axially as it bends.  A beam point at x moves toward the clamp by

    u(x) = -1/2 int_0^x w'(s)^2 ds = -1/2 q_f.G(x).q_f,    G_ij(x) = int_0^x psi_i' psi_j',

so the tip point P0 sits at (r + L_f + u(L_f), w(L_f)) in the slewing frame A (exact in the
links' kinematics: their positions carry u(L_f) to every order), and the beam's kinetic
energy gains, to the second order in q_f that first-order equations need,

    1/2 int rho [2 (rdot - thdot w) udot + 2 (wdot + thdot (r + x)) thdot u + ...] dx
      = rdot int rho udot dx + thdot^2 int rho (r + x) u dx + (third order),

i.e. -rdot q_f.P0.qd_f - thdot^2 (r q_f.P0.q_f + q_f.P1.q_f) / 2 with
P0 = rho int G(x) dx and P1 = rho int x G(x) dx.

These integrals are computed here by quadrature of G(x) itself (a cumulative integral of
the slope products, then integrated again), not by fsms's single integrals with the
weights (L - x) and (L^2 - x^2) / 2; the assumed-mode shapes come from
:func:`fsms.model.basis.shapes` (inputs, not what is under test).

and, to third order, thdot int rho (u wdot - w udot) (the turning frame's Coriolis and
tangential terms on the shortening, with H[k] = rho int psi_k G(x) dx).

fsms keeps the terms through the shortening up to second order in the deflection in the
equations (third in the Lagrangian); this reference keeps everything the shortened
kinematics of the links give.  ``tests/test_stiffening.py`` compares the part of
d F / d q_f at q_f = 0 that depends on the base motion, and the equations at a bent beam
to their second order in the deflection.
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from sympy.physics.mechanics import (
    LagrangesMethod,
    Lagrangian,
    Point,
    ReferenceFrame,
    RigidBody,
    dynamicsymbols,
    inertia,
)

from .mechanics_model import (
    MechanicsEquations,
    NumericReference,
    constants_from_params,
    lambdify_equations,
    to_plain,
)

__all__ = ["numeric_model", "shortening_integrals"]


def shortening_integrals(params) -> tuple[np.ndarray, ...]:
    """G(L), rho int G dx, rho int x G dx and H[k] = rho int psi_k G dx by repeated
    trapezoidal quadrature on a fine grid (Richardson-extrapolated: error far below the
    comparison's tolerance)."""
    from scipy.integrate import cumulative_trapezoid, trapezoid

    from fsms.model.basis import shapes

    beam, n = params.beam, params.model.modes
    L, rho = beam.length, beam.mass_per_length

    def once(k: int):
        x = np.linspace(0.0, L, k)
        d = shapes(params.model.basis, n, x / L, 1) / L
        psi = shapes(params.model.basis, n, x / L, 0)
        prod = d[:, None, :] * d[None, :, :]
        Gx = cumulative_trapezoid(prod, x, axis=-1, initial=0.0)
        H = rho * trapezoid(psi[:, None, None, :] * Gx[None], x, axis=-1)
        return (Gx[..., -1], rho * trapezoid(Gx, x, axis=-1), rho * trapezoid(Gx * x, x, axis=-1),
                H)

    coarse, fine = once(4001), once(8001)
    return tuple((4 * f - c) / 3 for f, c in zip(fine, coarse))


def _build(consts, G, P0, P1, H):
    nl, nm = consts.n_links, consts.n_modes
    q_r = list(dynamicsymbols(f"q_r1:{nl + 1}"))
    q_f = list(dynamicsymbols(f"q_f1:{nm + 1}"))
    u = list(sp.symbols(f"u_1:{nl + 1}"))
    r, theta = dynamicsymbols("r theta")
    t = dynamicsymbols._t

    N = ReferenceFrame("N")
    O = Point("O")
    O.set_vel(N, 0)
    A = N.orientnew("A", "Axis", [theta, N.z])
    C = O.locatenew("C", r * A.x)

    qf = sp.Matrix(q_f)
    qfd = qf.diff(t)
    S0, S1 = sp.Matrix(consts.S0), sp.Matrix(consts.S1)
    rd, thd = r.diff(t), theta.diff(t)
    L, rho = consts.L_f, consts.rho
    m_b = rho * L
    T_beam = sp.Rational(1, 2) * (
        m_b * rd**2 - 2 * rd * thd * (S0.T * qf)[0] + thd**2 * (qf.T * consts.Mb * qf)[0]
        + (qfd.T * consts.Mb * qfd)[0] + 2 * thd * ((r * S0 + S1).T * qfd)[0]
        + thd**2 * (m_b * r**2 + r * rho * L**2 + rho * L**3 / 3))
    # the shortening's second-order kinetic energy (module docstring)
    T_short = (-rd * (qf.T * P0 * qfd)[0]
               - thd**2 * (r * (qf.T * P0 * qf)[0] + (qf.T * P1 * qf)[0]) / 2)
    # third order: thdot rho int (u wdot - w udot), with rho int psi_k u = -q_f.H[k].q_f / 2
    psi_u = [-(qf.T * Hk * qf)[0] / 2 for Hk in H]
    T_short += thd * sum((qfd[k] * psi_u[k] - qf[k] * psi_u[k].diff(t) for k in range(nm)),
                         sp.S.Zero)
    V_beam = sp.Rational(1, 2) * (qf.T * consts.Kb * qf)[0]

    w_tip = sum((p * x for p, x in zip(consts.psiL, q_f, strict=True)), sp.S.Zero)
    slope = sum((p * x for p, x in zip(consts.dpsiL, q_f, strict=True)), sp.S.Zero)
    u_tip = -(qf.T * G * qf)[0] / 2
    P = C.locatenew("P0", (L + u_tip) * A.x + w_tip * A.y)
    F_prev = A.orientnew("F0", "Axis", [slope, A.z])
    bodies, forces = [], []
    for j in range(nl):
        Lj = F_prev.orientnew(f"L{j + 1}", "Axis", [q_r[j], F_prev.z])
        Gp = P.locatenew(f"G{j + 1}", consts.c[j] * Lj.x)
        Gp.set_vel(N, Gp.pos_from(O).dt(N))
        bodies.append(RigidBody(f"link{j + 1}", Gp, Lj, consts.m[j],
                                (inertia(Lj, 0, 0, consts.J[j]), Gp)))
        forces += [(Lj, u[j] * A.z), (F_prev, -u[j] * A.z)]
        P = P.locatenew(f"P{j + 1}", consts.l[j] * Lj.x)
        F_prev = Lj
    Lag = Lagrangian(N, *bodies) + T_beam + T_short - V_beam
    q = q_r + q_f
    return LagrangesMethod(Lag, q, forcelist=forces, frame=N), q, u, r, theta


def numeric_model(params) -> NumericReference:
    """``M(q) qdd = F(q, qd, u, base)`` of the rig with the shortened kinematics."""
    consts = constants_from_params(params)
    mat = lambda a: sp.Matrix(a.shape[0], a.shape[1],  # noqa: E731
                              lambda i, j: sp.Float(float(a[i, j]), 17))
    G, P0, P1, H = shortening_integrals(params)
    G, P0, P1 = mat(G), mat(P0), mat(P1)
    lm, q, u, r, theta = _build(consts, G, P0, P1, [mat(Hk) for Hk in H])
    lm.form_lagranges_equations()
    (M, F), qs, qds, _, base = to_plain([lm.mass_matrix, lm.forcing], q, r, theta)
    if M.has(sp.Symbol("theta")) or F.has(sp.Symbol("theta")):
        M, F = sp.simplify(M), sp.simplify(F)
    return lambdify_equations(MechanicsEquations(q=qs, qd=qds, u=u, base=base, M=M, F=F,
                                                 lm=lm))
