"""Equations of motion of an FSMS from its energies (SymPy).

The structure of the equations depends only on the formulation, the number of micro links
and the number of assumed modes; every physical number (beam integrals, link geometry) is a
symbol.  One derivation therefore serves every rig and basis with that structure, and is
cached on disk by :func:`derive`.

Equations (generalized coordinates q = [q_r1.., q_f1..], x = [q, qdot]):

    M(q) qddot + h(q, qdot) + D qdot + K q = B u + f_base(q, qdot, base)

with ``base = (r, rdot, rddot, thdot, thddot)`` the prescribed radial position and slew rate
of the cylindrical macro manipulator (its vertical axis z does not excite horizontal bending).
The damping D is numeric (see :mod:`fsms.model.compile`).

Formulations
------------
``full``
    Exact planar kinematics of every link in the frame that rotates with the macro slew.  The
    beam tip is at (r + L_f, w(L_f)) and turns by the tip slope w'(L_f); link j's absolute
    angle is phi_j = w'(L_f) + q_r1 + .. + q_rj.  Joint torques act on the relative angles,
    so the reaction on the beam comes out of the kinematics.  Generalized inertia forces are
    formed by projecting accelerations on partial velocities (Kane), which keeps the
    expressions compact: planar vectors are sums of c * e(angle), and dot products become
    cosines of angle differences that SymPy cancels on construction.  Base motion also
    stiffens the beam through its axial shortening: the tip's shortening is in the links'
    kinematics, the beam's own to first order (:func:`_beam_shortening_forces`, decision
    D6); ``model.stiffening = false`` zeroes its constants.
``paper``
    Eqs. 2, 6, 7 and 8-9 as printed: a point mass m_r at distance c from the joint, the joint
    angle entering the kinetic energy as if absolute, and generalized forces u dq_r +
    u psi'(L_f) dq_f.  One link, fixed base.
``lumped``
    Eq. 8 with the coefficients given directly (eqs. 17-18): M_rr, M_rf cos q_r, M_ff, K_ff, b.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass, field

import sympy as sp

from .._paths import cache_dir  # re-exported: it always lived here
from ..errors import InputError
from .key import SCHEMA, model_key  # model_key re-exported: it always lived here

__all__ = ["SymbolicModel", "cache_dir", "derive", "derive_uncached", "model_key"]

_SCHEMA = SCHEMA  # the derivation's schema number lives with the cache key (model/key.py)


@dataclass(frozen=True, eq=False)
class SymbolicModel:
    """Symbolic equations of motion of one model structure.

    Attributes
    ----------
    formulation, n_links, n_modes : structure of the model
    q, qd, qdd : generalized coordinates, velocities, accelerations (tuples of Symbols)
    base : (r, rdot, rddot, thdot, thddot) Symbols of the macro manipulator motion
    params : parameter Symbols, in the order of the numeric parameter vector
    M, h, K, B, f_base : the terms of the equations above (SymPy matrices)
    outputs : name -> expression in q, qd, qdd and base
    latex_names : Symbol -> LaTeX, for rendering
    """

    formulation: str
    n_links: int
    n_modes: int
    q: tuple
    qd: tuple
    qdd: tuple
    base: tuple
    params: tuple
    M: sp.Matrix
    h: sp.Matrix
    K: sp.Matrix
    B: sp.Matrix
    f_base: sp.Matrix
    outputs: dict
    latex_names: dict = field(default_factory=dict)

    @property
    def dofs(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.q)

    @property
    def n(self) -> int:
        return len(self.q)

    def latex(self) -> str:
        """The equations in the matrix form of the paper's eq. 8, as LaTeX."""
        names = dict(self.latex_names)
        lat = lambda e: sp.latex(e, symbol_names=names)  # noqa: E731
        qdd = sp.Matrix(self.qdd)
        q = sp.Matrix(self.q)
        n_in = self.B.shape[1]
        u = sp.Matrix([sp.Symbol(f"u_{j + 1}") for j in range(n_in)])
        lines = [
            lat(self.M) + lat(qdd) + " + " + lat(self.h) + " + " + lat(self.K) + lat(q)
            + " = " + lat(self.B) + lat(u)
            + (" + f_{\\mathrm{base}}" if any(e != 0 for e in self.f_base) else ""),
        ]
        if any(e != 0 for e in self.f_base):
            lines.append("f_{\\mathrm{base}} = " + lat(self.f_base))
        return "\n\n".join(lines)


# ------------------------------------------------------------------ symbols


def _symbols(formulation: str, n_links: int, n_modes: int):
    names: dict = {}
    q_r = [sp.Symbol(f"q_r{j + 1}") for j in range(n_links)]
    q_f = [sp.Symbol(f"q_f{i + 1}") for i in range(n_modes)]
    q = q_r + q_f
    qd = [sp.Symbol(f"qd_{s.name[2:]}") for s in q]
    qdd = [sp.Symbol(f"qdd_{s.name[2:]}") for s in q]
    for s, sd, sdd in zip(q, qd, qdd):
        sub = s.name[2:]
        core = f"q_{{{sub}}}"
        names[s], names[sd], names[sdd] = core, f"\\dot{{q}}_{{{sub}}}", f"\\ddot{{q}}_{{{sub}}}"
    base = sp.symbols("r rd rdd thd thdd")
    names.update(zip(base, ["r", "\\dot{r}", "\\ddot{r}", "\\dot{\\theta}", "\\ddot{\\theta}"]))
    return q_r, q_f, q, qd, qdd, base, names


def _sym(name: str, latex: str, names: dict) -> sp.Symbol:
    s = sp.Symbol(name, real=True)
    names[s] = latex
    return s


def _symmetric_symbols(stem: str, latex: str, n: int, names: dict) -> sp.Matrix:
    """Symmetric n x n matrix of symbols stem_i_j (i <= j), LaTeX ``latex`` with the index."""
    out = sp.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            idx = f"{i + 1}{j + 1}" if n < 10 else f"{i + 1},{j + 1}"
            out[i, j] = out[j, i] = _sym(f"{stem}_{i + 1}_{j + 1}", latex.format(idx=idx),
                                         names)
    return out


def _beam_symbols(n: int, names: dict):
    Mb = _symmetric_symbols("Mb", "M^{{b}}_{{{idx}}}", n, names)
    Kb = _symmetric_symbols("Kb", "K^{{b}}_{{{idx}}}", n, names)
    vec = lambda stem, tex: [_sym(f"{stem}_{i + 1}", tex.format(i=i + 1), names)  # noqa: E731
                             for i in range(n)]
    psiL = vec("psiL", "\\psi_{{{i}}}(L_f)")
    dpsiL = vec("dpsiL", "\\psi'_{{{i}}}(L_f)")
    ddpsiG = vec("ddpsiG", "\\psi''_{{{i}}}(x_g)")
    S0 = vec("S0", "S^{{0}}_{{{i}}}")
    S1 = vec("S1", "S^{{1}}_{{{i}}}")
    Lf = _sym("L_f", "L_f", names)
    eb = _sym("e_b", "e_b", names)
    return Mb, Kb, psiL, dpsiL, ddpsiG, S0, S1, Lf, eb


def _flat_unique(*groups) -> list:
    out, seen = [], set()
    for g in groups:
        items = list(g) if not isinstance(g, sp.MatrixBase) else list(g)
        for s in items:
            if isinstance(s, sp.Symbol) and s not in seen:
                seen.add(s)
                out.append(s)
    return out


# ------------------------------------------------------------------ planar vector algebra


class _Vec:
    """Planar vector as {angle: coefficient}, meaning sum c * (cos angle, sin angle)."""

    __slots__ = ("terms",)

    def __init__(self, terms=None):
        self.terms = {}
        for a, c in (terms or {}).items():
            self._add(a, c)

    def _add(self, angle, coef):
        if coef == 0:
            return
        self.terms[angle] = self.terms.get(angle, 0) + coef

    def __add__(self, other):
        out = _Vec(self.terms)
        for a, c in other.terms.items():
            out._add(a, c)
        return out

    def scale(self, k):
        return _Vec({a: k * c for a, c in self.terms.items()})

    def perp(self):
        """z x v: every term turns by +90 degrees."""
        return _Vec({a + sp.pi / 2: c for a, c in self.terms.items()})

    def dot(self, other):
        return sp.Add(*[c1 * c2 * sp.cos(a1 - a2)
                        for a1, c1 in self.terms.items() for a2, c2 in other.terms.items()])

    def map_coef(self, fn):
        return _Vec({a: fn(c) for a, c in self.terms.items()})


def _ddt(expr, coords, rates):
    """Total time derivative by the chain rule over (coordinate, rate) pairs."""
    return sp.Add(*[sp.diff(expr, x) * xd for x, xd in zip(coords, rates) if expr.has(x)])


def _vec_ddt(v: _Vec, coords, rates, angle_rate):
    """d/dt of sum c e(a): sum (dc/dt) e(a) + c (da/dt) e(a + 90 deg)."""
    out = _Vec()
    for a, c in v.terms.items():
        out._add(a, _ddt(c, coords, rates))
        out._add(a + sp.pi / 2, c * angle_rate(a))
    return out


# ------------------------------------------------------------------ formulations


def _taylor(expr, x, order: int, memo: dict) -> list:
    """Taylor coefficients [c_0 .. c_order] of ``expr`` in ``x`` about x = 0.

    Built bottom-up over the expression tree (sums add, products convolve, integer powers
    repeat the product, sin/cos expand about their x-free angle), so each small factor is
    expanded once instead of differentiating the whole expression ``order`` times; any other
    node falls back to c_k = d^k expr / dx^k (0) / k!.  ``memo`` shares repeated subtrees.
    """
    if not expr.has(x):
        return [expr] + [sp.Integer(0)] * order
    hit = memo.get(expr)
    if hit is not None:
        return hit
    zero = sp.Integer(0)
    if expr == x:
        out = [zero, sp.Integer(1)] + [zero] * (order - 1) if order >= 1 else [zero]
    elif expr.is_Add:
        # one Add per coefficient (adding term by term re-flattens a growing sum)
        parts = [_taylor(arg, x, order, memo) for arg in expr.args]
        out = [sp.Add(*[p[k] for p in parts]) for k in range(order + 1)]
    elif expr.is_Mul:
        # the factors free of x scale every coefficient: multiply them in once
        const = sp.Mul(*[arg for arg in expr.args if not arg.has(x)])
        out = None
        for arg in expr.args:
            if arg.has(x):
                s = _taylor(arg, x, order, memo)
                out = s if out is None else _convolve(out, s, order)
        out = [const * c for c in out]
    elif expr.is_Pow and expr.exp.is_Integer and expr.exp > 0 and not expr.exp.has(x):
        base = _taylor(expr.base, x, order, memo)
        out = base
        for _ in range(int(expr.exp) - 1):
            out = _convolve(out, base, order)
    elif isinstance(expr, (sp.sin, sp.cos)) and order <= 2:
        # f(a0 + d), d = a1 x + a2 x^2 + ..: f(a0) + f'(a0) d + f''(a0) d^2 / 2
        a = _taylor(expr.args[0], x, order, memo)
        f = type(expr)
        f0 = f(a[0])
        f1 = sp.cos(a[0]) if f is sp.sin else -sp.sin(a[0])
        out = [f0]
        if order >= 1:
            out.append(f1 * a[1])
        if order >= 2:
            out.append(f1 * a[2] - f0 * a[1] ** 2 / 2)
    else:
        out, deriv = [], expr
        for k in range(order + 1):
            out.append(deriv.xreplace({x: 0}) / sp.factorial(k))
            if k < order:
                deriv = sp.diff(deriv, x)
    memo[expr] = out
    return out


def _convolve(a: list, b: list, order: int) -> list:
    """Product of two truncated series (coefficient lists), truncated at ``order``."""
    return [sp.Add(*[a[i] * b[k - i] for i in range(k + 1) if a[i] != 0 and b[k - i] != 0])
            for k in range(order + 1)]


class _ShorteningOrder:
    """Keep an expression's terms without the tip's shortening whole, and those through it
    (the bookkeeping symbol ``lam``, in which the expression is a polynomial of degree <= 2)
    up to ``order`` in the deflection (q_f, qd_f together): E(0) + [E(1) - E(0)] truncated,
    with E(1) - E(0) = E'(0) + E''(0) / 2 and the truncation a Taylor expansion in eps after
    q_f -> eps q_f, qd_f -> eps qd_f (the joint angles stay exact).

    Both expansions are Taylor coefficients built over the expression tree (:func:`_taylor`);
    differentiating the whole expression once per order cost seconds per structure (decision
    in docs/decisions.md, issue 16).  tests/test_derive_speed_identity.py checks the result
    against the differentiating version it replaced (tests/reference/derive_v6.py).
    """

    def __init__(self, lam, q_f, qd_f):
        self.lam = lam
        self.eps = sp.Symbol("eps")
        self.scale = {s: self.eps * s for s in list(q_f) + list(qd_f)}

    def __call__(self, expr, order: int):
        lam, eps = self.lam, self.eps
        if not expr.has(lam):
            return expr
        in_lam = _taylor(expr, lam, 2, {})
        through = (in_lam[1] + in_lam[2]).xreplace(self.scale)
        kept = sp.Add(*_taylor(through, eps, order, {}))
        return in_lam[0] + kept


def _derive_full(n_links: int, n_modes: int) -> SymbolicModel:
    q_r, q_f, q, qd, qdd, base, names = _symbols("full", n_links, n_modes)
    r, rd, rdd, thd, thdd = base
    Mb, Kb, psiL, dpsiL, ddpsiG, S0, S1, Lf, eb = _beam_symbols(n_modes, names)
    m = [_sym(f"m_{j + 1}", f"m_{{{j + 1}}}", names) for j in range(n_links)]
    ln = [_sym(f"l_{j + 1}", f"l_{{{j + 1}}}", names) for j in range(n_links)]
    c = [_sym(f"c_{j + 1}", f"c_{{{j + 1}}}", names) for j in range(n_links)]
    J = [_sym(f"J_{j + 1}", f"J_{{{j + 1}}}", names) for j in range(n_links)]

    w_L = sp.Add(*[p * x for p, x in zip(psiL, q_f)])
    slope = sp.Add(*[p * x for p, x in zip(dpsiL, q_f)])
    phi = [slope + sp.Add(*q_r[: j + 1]) for j in range(n_links)]
    # Angular rates: phi_j' relative to the rotating frame; the frame itself turns at thd.
    coords = list(q) + [r, rd, thd] + list(qd)
    rates = list(qd) + [rd, rdd, thdd] + list(qdd)

    def angle_rate(a):
        # angles are 0, pi/2 multiples plus a phi_j: their rate is the rate of the phi part
        return _ddt(a, q, qd)

    def velocity(pos: _Vec) -> _Vec:
        rel = _vec_ddt(pos, [r] + list(q), [rd] + list(qd), angle_rate)
        return rel + pos.perp().scale(thd)

    def acceleration(vel: _Vec) -> _Vec:
        return _vec_ddt(vel, coords, rates, angle_rate) + vel.perp().scale(thd)

    # The bent beam's tip moves toward the clamp by u(L_f) = -1/2 q_f.G.q_f (axial
    # shortening), scaled here by the bookkeeping symbol lam (1 in the model).  The links'
    # inertia loads due to the base motion do work through it: kept to second order in the
    # deflection in the equations (third in the Lagrangian), this is the geometric stiffness
    # of their axial loads and, when a link stands across the bent beam, its centrifugal and
    # Coriolis coupling with the shortening (decision D6).  The base-free terms through it
    # (the links' axial inertia, fourth order in the Lagrangian, comes with the curvature's
    # nonlinearity and the beam's own axial inertia, not modelled) are left out, so the
    # fixed-base equations are those of the linear-deflection model.  G = 0
    # (model.stiffening = false) restores the linear-deflection kinematics.
    G = _shortening_symbols(n_modes, names)[0]
    lam = sp.Symbol("lam")
    u_L = -sp.Rational(1, 2) * sp.Add(*[G[i, k] * q_f[i] * q_f[k] for i in range(n_modes)
                                        for k in range(n_modes)])
    tip = _Vec({sp.Integer(0): r + Lf + lam * u_L, sp.pi / 2: w_L})
    n = len(q)
    zero_base = {rd: 0, rdd: 0, thd: 0, thdd: 0}
    Mmat = sp.zeros(n, n)
    h = sp.zeros(n, 1)  # generalized inertia forces at qdd = 0, base at rest
    Q_base = sp.zeros(n, 1)  # the part of them due to the macro motion
    # Beam (continuous): the transverse inertial acceleration in the rotating frame is
    # wdd + thdd (r + x) + 2 thd rd - thd^2 w; its projection on psi_i gives, with
    # S0 = rho int psi, S1 = rho int x psi:
    for i in range(n_modes):
        k = n_links + i
        for jj in range(n_modes):
            Mmat[k, n_links + jj] += Mb[i, jj]
        Q_base[k] += (thdd * (r * S0[i] + S1[i]) + 2 * thd * rd * S0[i]
                      - thd**2 * sp.Add(*[Mb[i, jj] * q_f[jj] for jj in range(n_modes)]))
    joint = tip
    no_qdd = {x: 0 for x in qdd}
    shortened = _ShorteningOrder(lam, q_f, qd[n_links:])
    for j in range(n_links):
        e_j = _Vec({phi[j]: sp.Integer(1)})
        com = joint + e_j.scale(c[j])
        v = velocity(com)
        a0 = acceleration(v).map_coef(lambda e: e.xreplace(no_qdd))
        # Split each coefficient into its base-at-rest part and the (expanded, small) rest,
        # so that h stays factored (phi_j' appears squared, not multiplied out).
        a_rest = a0.map_coef(lambda e: e.xreplace(zero_base))
        a_base = _Vec({ang: sp.expand(cf - cf.xreplace(zero_base))
                       for ang, cf in a0.terms.items()})
        partial = [v.map_coef(lambda e, s=s: sp.diff(e, s)) for s in qd]
        # angular velocity thd + phi_j', partial derivatives are constants; the angular
        # acceleration at qdd = 0 is thdd (phi_j' has constant coefficients)
        w_partial = [sp.diff(_ddt(phi[j], q, qd), s) for s in qd]
        for k in range(n):
            if not partial[k].terms and w_partial[k] == 0:
                continue
            h[k] += m[j] * a_rest.dot(partial[k]).xreplace({lam: 0})  # base-free
            Q_base[k] += (shortened(m[j] * a_base.dot(partial[k]), 2)
                          + J[j] * w_partial[k] * thdd)
            for l in range(k, n):
                val = m[j] * partial[k].dot(partial[l]) + J[j] * w_partial[k] * w_partial[l]
                Mmat[k, l] += val.xreplace({lam: 0})
        joint = joint + e_j.scale(ln[j])
    joint = joint.map_coef(lambda e: e.xreplace({lam: 1}))
    for k in range(n):
        for l in range(k):
            Mmat[k, l] = Mmat[l, k]
    ex = _Vec({sp.Integer(0): sp.Integer(1)})
    Q_base[n_links:, 0] += _beam_shortening_forces(q_f, qd[n_links:], r, velocity,
                                                   acceleration, ex, names)
    f_base = -Q_base
    K = sp.zeros(n, n)
    K[n_links:, n_links:] = Kb
    B = sp.zeros(n, n_links)
    for j in range(n_links):
        B[j, j] = 1
    ee = joint  # end of the last link
    ey = _Vec({sp.pi / 2: sp.Integer(1)})
    tip = tip.map_coef(lambda e: e.xreplace({lam: 1}))
    tip_acc = acceleration(velocity(tip)).dot(ey)
    outputs = {
        "tip_displacement": w_L,
        "tip_slope": slope,
        "strain": eb / 2 * sp.Add(*[p * x for p, x in zip(ddpsiG, q_f)]),
        "tip_acceleration": sp.expand(tip_acc),
        "end_effector_x": ee.dot(ex),
        "end_effector_y": ee.dot(ey),
    }
    for j in range(n_links):
        outputs[f"joint_angle_{j + 1}"] = q_r[j]
        outputs[f"link_angle_{j + 1}"] = phi[j]
    params = _flat_unique(m, ln, c, J, [Lf, eb], Mb, Kb, psiL, dpsiL, ddpsiG, S0, S1,
                          *_shortening_symbols(n_modes, names),
                          *_modal_shortening_symbols(n_modes, names))
    return SymbolicModel("full", n_links, n_modes, tuple(q), tuple(qd), tuple(qdd), tuple(base),
                         tuple(params), Mmat, h, K, B, f_base, outputs, names)


def _shortening_symbols(n: int, names: dict) -> tuple[sp.Matrix, sp.Matrix, sp.Matrix]:
    """G = int psi_i' psi_j' dx (tip) and P^k = rho int x^k G(x) dx, k = 0, 1 (beam), with
    G(x) = int_0^x psi_i' psi_j' (see fsms.model.basis.BeamConstants)."""
    G = _symmetric_symbols("G", "G_{{{idx}}}", n, names)
    P0 = _symmetric_symbols("P0", "P^{{0}}_{{{idx}}}", n, names)
    P1 = _symmetric_symbols("P1", "P^{{1}}_{{{idx}}}", n, names)
    return G, P0, P1


def _modal_shortening_symbols(n: int, names: dict) -> list[sp.Matrix]:
    """H[k]_ij = rho int psi_k G_ij(x) dx (fsms.model.basis.BeamConstants.shortening_modal)."""
    return [_symmetric_symbols(f"H{k + 1}", f"H^{{{{{k + 1}}}}}_{{{{{{idx}}}}}}", n, names)
            for k in range(n)]


def _beam_shortening_forces(q_f, qd_f, r, velocity, acceleration, ex, names) -> sp.Matrix:
    """Generalized inertia forces of the base motion through the beam's own axial shortening.

    A bent beam's point x moves toward the clamp by u(x) = -1/2 int_0^x w'^2 ds, i.e.
    u(x) = -1/2 q_f.G(x).q_f, so it is at (r + x + u, w) in the turning frame, with partial
    velocities (du/dqd_i, psi_i) = (-G_i(x).q_f, psi_i).  Its inertia force on mode i is
    rho int [a_x (-G_i(x).q_f) + a_y psi_i] dx; beyond the terms without u (the caller's)
    this keeps the part due to the base motion up to third order in the deflection:

    - second order (the geometric stiffness of the beam's own axial inertia load): a_x of the
      straight beam, r'' - thd^2 (r + x), affine in x, through rho int x^k u = -q.P^k.q / 2;
    - third order (the turning frame's tangential and Coriolis terms on the shortening):
      a_y gains thdd u + 2 thd u' and a_x gains -thdd w - 2 thd w', through
      rho int psi_k u = -q.H^k.q / 2 and rho int G_i(x).q w = sum_jl q_j q_l H^l_ij.

    Left out: the beam's own axial inertia (u'' in a_x, present at rest) and u in its
    centrifugal term (-thd^2 u in a_x), fourth order in its energy (decision D6).  With the
    base at rest every term here is zero.  Returns the forces on the modal rows.
    """
    n = len(q_f)
    _, P0, P1 = _shortening_symbols(n, names)
    H = _modal_shortening_symbols(n, names)
    qv, qdv = sp.Matrix(q_f), sp.Matrix(qd_f)
    # gradients of rho int x^k u(x) dx = -1/2 q_f.P^k.q_f (symmetric P^k: -P^k q_f)
    du_moment = [-P * qv for P in (P0, P1)]
    x = sp.Symbol("x", real=True)
    beam_point = _Vec({sp.Integer(0): r + x})
    a_beam = sp.Poly(sp.expand(acceleration(velocity(beam_point)).dot(ex)), x)
    if a_beam.degree() > 1:
        raise AssertionError("expected an axial acceleration affine in x (rigid frame)")
    coeff = [a_beam.coeff_monomial(x**k) for k in range(2)]
    out = coeff[0] * du_moment[0] + coeff[1] * du_moment[1]
    thd, thdd = sp.Symbol("thd"), sp.Symbol("thdd")
    for i in range(n):
        # rho int psi_i u = -1/2 q.H^i.q and its rate; rho int G_i.q w and G_i.q w'
        psi_u = -(qv.T * H[i] * qv)[0] / 2
        psi_ud = -(qv.T * H[i] * qdv)[0]
        g_w = sp.Add(*[H[l][i, j] * q_f[j] * q_f[l] for j in range(n) for l in range(n)])
        g_wd = sp.Add(*[H[l][i, j] * q_f[j] * qd_f[l] for j in range(n) for l in range(n)])
        out[i] += thdd * (psi_u + g_w) + 2 * thd * (psi_ud + g_wd)
    return out


def _lagrange(T, q, qd):
    """M = d2T/dqd2 and the velocity terms from Christoffel symbols (no potential)."""
    n = len(q)
    M = sp.Matrix(n, n, lambda i, j: sp.diff(T, qd[i], qd[j]))
    h = sp.zeros(n, 1)
    for i in range(n):
        h[i] = sp.expand(sp.Add(*[
            (sp.diff(M[i, j], q[k]) - sp.Rational(1, 2) * sp.diff(M[j, k], q[i])) * qd[j] * qd[k]
            for j in range(n) for k in range(n)]))
    return M, h


def _derive_paper(n_modes: int) -> SymbolicModel:
    q_r, q_f, q, qd, qdd, base, names = _symbols("paper", 1, n_modes)
    Mb, Kb, psiL, dpsiL, ddpsiG, S0, S1, Lf, eb = _beam_symbols(n_modes, names)
    m = _sym("m_1", "m_{r}", names)
    ln = _sym("l_1", "L_r", names)
    c = _sym("c_1", "c_{r}", names)
    qfd = sp.Matrix(qd[1:])
    wd = sp.Add(*[p * x for p, x in zip(psiL, qd[1:])])
    # eq. 6 (with c = L_r / 2 in the paper) plus eq. 4 generalised to N modes
    T = (sp.Rational(1, 2) * (qfd.T * Mb * qfd)[0]
         + sp.Rational(1, 2) * m * (wd**2 + c**2 * qd[0] ** 2 + 2 * wd * c * qd[0] * sp.cos(q[0])))
    M, h = _lagrange(T, q, qd)
    n = len(q)
    K = sp.zeros(n, n)
    K[1:, 1:] = Kb
    B = sp.Matrix([1] + list(dpsiL))  # eq. 7
    w_L = sp.Add(*[p * x for p, x in zip(psiL, q_f)])
    outputs = {
        "tip_displacement": w_L,
        "tip_slope": sp.Add(*[p * x for p, x in zip(dpsiL, q_f)]),
        "strain": eb / 2 * sp.Add(*[p * x for p, x in zip(ddpsiG, q_f)]),
        "tip_acceleration": sp.Add(*[p * x for p, x in zip(psiL, qdd[1:])]),
        "end_effector_x": Lf + ln * sp.cos(q[0]),
        "end_effector_y": w_L + ln * sp.sin(q[0]),
        "joint_angle_1": q[0],
        "link_angle_1": q[0],
    }
    params = _flat_unique([m, ln, c, Lf, eb], Mb, Kb, psiL, dpsiL, ddpsiG)
    return SymbolicModel("paper", 1, n_modes, tuple(q), tuple(qd), tuple(qdd), tuple(base),
                         tuple(params), M, h, K, B, sp.zeros(n, 1), outputs, names)


def _derive_lumped() -> SymbolicModel:
    q_r, q_f, q, qd, qdd, base, names = _symbols("lumped", 1, 1)
    M_rr, M_rf, M_ff, K_ff, b, psi, kf = (
        _sym(s, t, names) for s, t in [("M_rr", "M_{rr}"), ("M_rf", "M_{rf}"),
                                       ("M_ff", "M_{ff}"), ("K_ff", "K_{ff}"), ("b", "b"),
                                       ("psi_tip", "\\psi(L_f)"), ("K_form", "K_{form}")])
    T = (sp.Rational(1, 2) * (M_rr * qd[0] ** 2 + M_ff * qd[1] ** 2)
         + M_rf * sp.cos(q[0]) * qd[0] * qd[1])
    M, h = _lagrange(T, q, qd)
    K = sp.Matrix([[0, 0], [0, K_ff]])
    B = sp.Matrix([1, b])
    outputs = {
        "tip_displacement": psi * q[1],
        "strain": kf * q[1],
        "tip_acceleration": psi * qdd[1],
        "joint_angle_1": q[0],
        "link_angle_1": q[0],
    }
    params = (M_rr, M_rf, M_ff, K_ff, b, psi, kf)
    return SymbolicModel("lumped", 1, 1, tuple(q), tuple(qd), tuple(qdd), tuple(base), params,
                         M, h, K, B, sp.zeros(2, 1), outputs, names)


def derive_uncached(formulation: str, n_links: int, n_modes: int) -> SymbolicModel:
    """Derive the equations of one structure (no cache)."""
    if formulation == "full":
        return _derive_full(n_links, n_modes)
    if formulation == "paper":
        if n_links != 1:
            raise InputError(f"formulation 'paper' has exactly 1 link (got {n_links})")
        return _derive_paper(n_modes)
    if formulation == "lumped":
        if n_links != 1 or n_modes != 1:
            raise InputError("formulation 'lumped' has exactly 1 link and 1 mode")
        return _derive_lumped()
    raise InputError(f"unknown formulation {formulation!r}; expected full, paper or lumped")


# ------------------------------------------------------------------ cache


def derive(formulation: str, n_links: int, n_modes: int, *, cache: bool = True) -> SymbolicModel:
    """Derive (or load from the on-disk cache) the equations of one model structure."""
    if not cache:
        return derive_uncached(formulation, n_links, n_modes)
    path = cache_dir() / f"{model_key(formulation, n_links, n_modes)}.pkl"
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, TypeError):
        pass
    model = derive_uncached(formulation, n_links, n_modes)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        with open(tmp, "wb") as fh:
            pickle.dump(model, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)  # atomic: a concurrent reader never sees half a file
    except OSError:
        pass  # a read-only cache is not an error; the model is simply derived again
    return model
