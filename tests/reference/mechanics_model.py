"""Independent reference model of an FSMS written with ``sympy.physics.mechanics``.

The same physical system as fsms's ``full`` formulation, derived from scratch with
ReferenceFrame / Point / RigidBody / LagrangesMethod -- none of fsms's derivation code is
used.  Only the numeric beam constants (modal integrals and tip values of the assumed
modes) are taken from :func:`fsms.model.basis.beam_constants`: they are inputs, not what is
under test.

System
------
- Inertial frame N, origin O on the slew axis.  The macro manipulator's frame A turns by a
  prescribed theta(t) about N.z; the beam clamp C is at the prescribed radius r(t) on A.x.
- Euler-Bernoulli cantilever along A.x, w(x, t) = sum_i psi_i(x) q_fi(t).  A beam point at
  x is at (r + x, w) in A, so its inertial velocity is
  (rdot - thdot w) A.x + (wdot + thdot (r + x)) A.y and
  T_beam = 1/2 int rho |v|^2 dx
         = 1/2 [ m_b rdot^2 - 2 rdot thdot S0.q_f + thdot^2 q_f.Mb.q_f
                 + qd_f.Mb.qd_f + 2 thdot (r S0 + S1).qd_f
                 + thdot^2 (m_b r^2 + 2 r rho L^2 / 2 + rho L^3 / 3) ],
  with Mb = rho int psi_i psi_j, S0 = rho int psi_i, S1 = rho int x psi_i; the strain
  energy is V = 1/2 q_f.Kb.q_f.
- The tip P0 = C + L_f A.x + w(L_f) A.y carries the tip frame F0 (A turned by the tip slope
  w'(L_f)).  Link j is a rigid body in frame Lj, the previous frame turned by q_rj (so its
  absolute angle in A is w'(L_f) + q_r1 + .. + q_rj), with its centre of mass at c_j and
  next joint at l_j along Lj.x, mass m_j and central inertia J_j about z.
- Joint torque u_j acts on link j and -u_j on the previous body (link j-1, or the beam
  tip frame F0 for j = 1), given through the forcelist.

:func:`mechanics_equations` returns the symbolic ``M qdd = F`` (in plain symbols) and
:func:`numeric_model` the corresponding numeric callables for a :class:`fsms.Params`.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    msubs,
)

__all__ = ["Constants", "MechanicsEquations", "NumericReference", "build_lagranges_method",
           "constants_from_params", "lambdify_equations", "mechanics_equations",
           "numeric_model", "symbolic_constants", "to_plain"]


# ------------------------------------------------------------------ constants


@dataclass(frozen=True)
class Constants:
    """Numbers (or symbols) the equations are written with."""

    Mb: sp.Matrix
    Kb: sp.Matrix
    S0: list
    S1: list
    psiL: list
    dpsiL: list
    L_f: object
    rho: object
    m: list
    l: list
    c: list
    J: list

    @property
    def n_modes(self) -> int:
        return self.Mb.shape[0]

    @property
    def n_links(self) -> int:
        return len(self.m)


def constants_from_params(params) -> Constants:
    """Numeric constants of an fsms rig (beam constants from fsms.model.basis)."""
    from fsms.model.basis import beam_constants

    n = params.model.modes
    bc = beam_constants(params.beam, params.model.basis, n)
    f = lambda a: [sp.Float(float(v), 17) for v in a]  # noqa: E731
    return Constants(
        Mb=sp.Matrix(n, n, lambda i, j: sp.Float(float(bc.mass[i, j]), 17)),
        Kb=sp.Matrix(n, n, lambda i, j: sp.Float(float(bc.stiffness[i, j]), 17)),
        S0=f(bc.first_moment), S1=f(bc.second_moment),
        psiL=f(bc.psi_tip), dpsiL=f(bc.slope_tip),
        L_f=sp.Float(params.beam.length, 17), rho=sp.Float(params.beam.mass_per_length, 17),
        m=f([lk.mass for lk in params.links]), l=f([lk.length for lk in params.links]),
        c=f([lk.com for lk in params.links]), J=f([lk.inertia for lk in params.links]),
    )


def symbolic_constants(n_links: int, n_modes: int) -> tuple[Constants, list]:
    """The same constants as symbols (a user's parametric model); also returns the symbols."""
    n = n_modes
    Mb = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"Mb_{min(i, j) + 1}_{max(i, j) + 1}"))
    Kb = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"Kb_{min(i, j) + 1}_{max(i, j) + 1}"))
    vec = lambda stem, k: list(sp.symbols(f"{stem}_1:{k + 1}"))  # noqa: E731
    consts = Constants(Mb=Mb, Kb=Kb, S0=vec("S0", n), S1=vec("S1", n), psiL=vec("psiL", n),
                       dpsiL=vec("dpsiL", n), L_f=sp.Symbol("L_f"), rho=sp.Symbol("rho"),
                       m=vec("m", n_links), l=vec("l", n_links), c=vec("c", n_links),
                       J=vec("J", n_links))
    syms = sorted((Mb.free_symbols | Kb.free_symbols
                   | set(consts.S0 + consts.S1 + consts.psiL + consts.dpsiL
                         + consts.m + consts.l + consts.c + consts.J)
                   | {consts.L_f, consts.rho}), key=lambda s: s.name)
    return consts, syms


# ------------------------------------------------------------------ derivation


@dataclass
class MechanicsEquations:
    """``M(q) qdd = F(q, qd, u, base)`` in plain symbols, and the LagrangesMethod behind it."""

    q: list
    qd: list
    u: list
    base: list  # r, rd, rdd, thd, thdd
    M: sp.Matrix
    F: sp.Matrix
    lm: LagrangesMethod


def build_lagranges_method(consts: Constants):
    """Set up the system (frames, points, bodies, Lagrangian, forces): a LagrangesMethod.

    Returns ``(lm, q, u, r, theta)`` with dynamicsymbols ``q``, ``r``, ``theta``.
    """
    nl, nm = consts.n_links, consts.n_modes
    q_r = list(dynamicsymbols(f"q_r1:{nl + 1}"))
    q_f = list(dynamicsymbols(f"q_f1:{nm + 1}"))
    u = list(sp.symbols(f"u_1:{nl + 1}"))
    r, theta = dynamicsymbols("r theta")
    t = dynamicsymbols._t

    N = ReferenceFrame("N")
    O = Point("O")
    O.set_vel(N, 0)
    A = N.orientnew("A", "Axis", [theta, N.z])  # macro slew
    C = O.locatenew("C", r * A.x)  # beam clamp

    qf = sp.Matrix(q_f)
    qfd = qf.diff(t)
    S0 = sp.Matrix(consts.S0)
    S1 = sp.Matrix(consts.S1)
    rd, thd = r.diff(t), theta.diff(t)
    L, rho = consts.L_f, consts.rho
    m_b = rho * L
    # 1/2 int rho [(rd - thd w)^2 + (wd + thd (r + x))^2] dx, in modal integrals
    T_beam = sp.Rational(1, 2) * (
        m_b * rd**2 - 2 * rd * thd * (S0.T * qf)[0] + thd**2 * (qf.T * consts.Mb * qf)[0]
        + (qfd.T * consts.Mb * qfd)[0] + 2 * thd * ((r * S0 + S1).T * qfd)[0]
        + thd**2 * (m_b * r**2 + r * rho * L**2 + rho * L**3 / 3))
    V_beam = sp.Rational(1, 2) * (qf.T * consts.Kb * qf)[0]

    w_tip = sum((p * x for p, x in zip(consts.psiL, q_f, strict=True)), sp.S.Zero)
    slope = sum((p * x for p, x in zip(consts.dpsiL, q_f, strict=True)), sp.S.Zero)
    P = C.locatenew("P0", L * A.x + w_tip * A.y)
    F_prev = A.orientnew("F0", "Axis", [slope, A.z])  # beam tip frame
    bodies, forces = [], []
    for j in range(nl):
        Lj = F_prev.orientnew(f"L{j + 1}", "Axis", [q_r[j], F_prev.z])
        G = P.locatenew(f"G{j + 1}", consts.c[j] * Lj.x)
        G.set_vel(N, G.pos_from(O).dt(N))
        body = RigidBody(f"link{j + 1}", G, Lj, consts.m[j],
                         (inertia(Lj, 0, 0, consts.J[j]), G))
        bodies.append(body)
        forces += [(Lj, u[j] * A.z), (F_prev, -u[j] * A.z)]
        P = P.locatenew(f"P{j + 1}", consts.l[j] * Lj.x)
        F_prev = Lj

    Lag = Lagrangian(N, *bodies) + T_beam - V_beam
    q = q_r + q_f
    lm = LagrangesMethod(Lag, q, forcelist=forces, frame=N)
    return lm, q, u, r, theta


def to_plain(exprs, q, r, theta):
    """Replace dynamicsymbols (and their derivatives) by plain symbols."""
    t = dynamicsymbols._t
    qs = [sp.Symbol(f"q_{x.func.__name__[2:]}") for x in q]
    qds = [sp.Symbol(f"qd_{x.func.__name__[2:]}") for x in q]
    qdds = [sp.Symbol(f"qdd_{x.func.__name__[2:]}") for x in q]
    base = list(sp.symbols("r rd rdd thd thdd"))
    sub = {}
    for x, s, sd, sdd in zip(q, qs, qds, qdds, strict=True):
        sub[x.diff(t, 2)] = sdd
        sub[x.diff(t)] = sd
        sub[x] = s
    sub.update({r.diff(t, 2): base[2], r.diff(t): base[1], r: base[0],
                theta.diff(t, 2): base[4], theta.diff(t): base[3],
                theta: sp.Symbol("theta")})
    return [msubs(e, sub) for e in exprs], qs, qds, qdds, base


def mechanics_equations(consts: Constants) -> MechanicsEquations:
    """Form Lagrange's equations; return ``M qdd = F`` in plain symbols."""
    lm, q, u, r, theta = build_lagranges_method(consts)
    lm.form_lagranges_equations()
    (M, F), qs, qds, _, base = to_plain([lm.mass_matrix, lm.forcing], q, r, theta)
    if M.has(sp.Symbol("theta")) or F.has(sp.Symbol("theta")):
        # the absolute slew angle cannot matter; simplify it away if it survived
        M, F = sp.simplify(M), sp.simplify(F)
    return MechanicsEquations(q=qs, qd=qds, u=u, base=base, M=M, F=F, lm=lm)


# ------------------------------------------------------------------ numeric model


@dataclass
class NumericReference:
    """Numeric ``M(q)`` and ``F(q, qd, u, base)`` of the reference model (``M qdd = F``)."""

    n: int
    n_links: int
    _M: object
    _F: object

    def mass_matrix(self, q) -> np.ndarray:
        return np.array(self._M(*np.asarray(q, float)), dtype=float).reshape(self.n, self.n)

    def forcing(self, q, qd, u, base) -> np.ndarray:
        args = [*np.asarray(q, float), *np.asarray(qd, float),
                *np.atleast_1d(np.asarray(u, float)), *np.asarray(base, float)]
        return np.array(self._F(*args), dtype=float).reshape(self.n)

    def accelerations(self, q, qd, u, base) -> np.ndarray:
        return np.linalg.solve(self.mass_matrix(q), self.forcing(q, qd, u, base))


def lambdify_equations(eq: MechanicsEquations) -> NumericReference:
    """lambdify M(q) and F(q, qd, u, base) (numpy, common subexpressions eliminated)."""
    n = len(eq.q)
    M = sp.lambdify(eq.q, eq.M, modules="numpy", cse=True)
    F = sp.lambdify([*eq.q, *eq.qd, *eq.u, *eq.base], eq.F, modules="numpy", cse=True)
    return NumericReference(n=n, n_links=len(eq.u), _M=M, _F=F)


def numeric_model(params) -> NumericReference:
    """Reference numeric model of an fsms rig: ``M(q) qdd = F(q, qd, u, base)``.

    ``q = [q_r1.., q_f1..]``, ``base = (r, rdot, rddot, thdot, thddot)``; F contains the
    velocity, stiffness, input and base-motion terms (no damping).
    """
    return lambdify_equations(mechanics_equations(constants_from_params(params)))
