"""Geometrically exact reference: planar ANCF cable elements on a moving hub, rigid tip link.

Independent of ``fsms``: nothing here imports it.  The beam is neither linearised nor
expanded in assumed modes; its axial shortening under bending, its axial stretch and every
rigid-body rotation are exact, so centrifugal stiffening comes out of the kinematics
without being put in.

Beam (Gerstmayr & Shabana 2006, "Analysis of thin beams and cables using the absolute nodal
co-ordinate formulation", Nonlinear Dynamics 45, 109-130): the centre line is
r(x) = sum_k N_k(x) P_k with the cubic Hermite functions N_k of each element and nodal
coordinates per node (position r, slope vector r_x), all in absolute terms.  The strain
energy is exact in the centre-line geometry,

    U = 1/2 int EA eps^2 + EI kappa^2 dx,   eps = (r_x.r_x - 1) / 2,
    kappa = (r_x x r_xx) / |r_x|^3,

integrated by Gauss quadrature per element; its gradient and Hessian are formed in closed
form below.

Frame.  Coordinates are components in the frame A that turns with the hub by the prescribed
angle theta(t) about the vertical axis (origin on the axis).  The clamp is node 0, held at
(r(t), 0) with slope (1, 0) in A.  For a point with components p in A the inertial
acceleration is p'' + 2 thd J p' + thdd J p - thd^2 p (J: turn by +90 degrees), exactly.
Because every shape function multiplies x and y alike, the beam's inertia terms are
M e'' + 2 thd MJ e' + thdd MJ e - thd^2 M e with constant M = kron(Ms, I2) and
MJ = kron(Ms, J).

Tip link.  A rigid body (mass m, centre of mass at c from the joint, inertia J about it)
pinned at the last node, its joint locked at the angle q_r from the tip tangent: link angle
phi = atan2(s) + q_r with s the tip slope vector.  Its virtual work
m a_c . d p_c + J (thdd + phi'') d phi, with d phi = (J s / |s|^2) . d s, gives its
generalised inertia forces on the last node.  Their Jacobians are taken by complex steps
(the expressions are analytic in the coordinates).

Time integration: the generalized-alpha scheme in the form of Arnold & Bruls (2007,
"Convergence of the generalized-alpha scheme for constrained mechanical systems",
Multibody System Dynamics 18, 185-202), parameters from the spectral radius rho_inf as in
Chung & Hulbert (1993, J. Appl. Mech. 60, 371-375): second-order accurate, it damps the
axial modes (kHz) while leaving the bending modes of interest untouched to (omega h)^3.
Newton iterations with the exact tangent.

Checked in ``tests/test_stiffening.py`` against the published frequencies of rotating
cantilevers before it is used to check fsms.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, lu_factor, lu_solve

__all__ = ["AncfBeam", "Base", "TipLink", "quintic"]

try:  # small dense problems: threaded BLAS only adds contention (seconds on a busy machine)
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover - the reference still works, only slower
    threadpool_limits = None

_J = np.array([[0.0, -1.0], [1.0, 0.0]])


def _one_thread(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kw):
        with threadpool_limits(1) if threadpool_limits is not None else nullcontext():
            return fn(*args, **kw)
    return wrapper


@dataclass(frozen=True)
class TipLink:
    """Rigid link pinned at the beam tip, joint locked at ``angle`` (rad) from the tangent."""

    mass: float
    com: float
    inertia: float
    angle: float = 0.0


@dataclass(frozen=True)
class Base:
    """Hub state: radius r (m), its rate and acceleration, slew rate and acceleration."""

    r: float = 0.0
    rd: float = 0.0
    rdd: float = 0.0
    thd: float = 0.0
    thdd: float = 0.0


def quintic(distance: float, duration: float) -> Callable[[float], tuple[float, float, float]]:
    """Rest-to-rest s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5: value, rate, acceleration."""

    def f(t: float) -> tuple[float, float, float]:
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t >= duration:
            return distance, 0.0, 0.0
        u = t / duration
        return (distance * u**3 * (10 - 15 * u + 6 * u * u),
                distance * 30 * u * u * (1 - u) ** 2 / duration,
                distance * 60 * u * (1 - u) * (1 - 2 * u) / duration**2)
    return f


def _hermite(xi: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite functions of an element of length h and their x-derivatives at xi."""
    N = np.stack([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3),
                  3 * xi**2 - 2 * xi**3, h * (xi**3 - xi**2)], axis=-1)
    dN = np.stack([-6 * xi + 6 * xi**2, h * (1 - 4 * xi + 3 * xi**2),
                   6 * xi - 6 * xi**2, h * (3 * xi**2 - 2 * xi)], axis=-1) / h
    ddN = np.stack([-6 + 12 * xi, h * (-4 + 6 * xi), 6 - 12 * xi, h * (6 * xi - 2)],
                   axis=-1) / h**2
    return N, dN, ddN


class AncfBeam:
    """Clamped ANCF cable beam (``n_el`` elements) with an optional locked tip link.

    The state vector e holds the nodal pairs (position, slope) of nodes 1..n_el, each pair
    (x, y) in the hub frame A; node 0 is the clamp.
    """

    def __init__(self, length: float, EI: float, EA: float, rho: float, n_el: int,
                 tip: TipLink | None = None, n_gauss: int = 5):
        self.L, self.EI, self.EA, self.rho, self.n_el, self.tip = length, EI, EA, rho, n_el, tip
        self.h = h = length / n_el
        xg, wg = np.polynomial.legendre.leggauss(n_gauss)
        xi = (xg + 1) / 2
        self._w = wg / 2 * h
        N, self._dN, self._ddN = _hermite(xi, h)
        npair = 2 * (n_el + 1)
        Ms = np.zeros((npair, npair))
        me = np.einsum("g,gk,gl->kl", self._w * rho, N, N)
        for e in range(n_el):
            Ms[2 * e:2 * e + 4, 2 * e:2 * e + 4] += me
        self.M = np.kron(Ms, np.eye(2))
        self.MJ = np.kron(Ms, _J)
        self.n_all = 2 * npair
        self.free = np.arange(4, self.n_all)
        self.n = self.free.size
        # Hessians of eps and of c = r_x x r_xx on the element dofs (2 k + d): constant
        dN, ddN = self._dN, self._ddN
        Cab = np.array([[0.0, 1.0], [-1.0, 0.0]])  # d2 c / da_d db_d'
        self._H_eps = np.einsum("gk,gl,de->gkdle", dN, dN, np.eye(2)).reshape(-1, 8, 8)
        self._H_c = (np.einsum("gk,gl,de->gkdle", dN, ddN, Cab)
                     + np.einsum("gk,gl,ed->gkdle", ddN, dN, Cab)).reshape(-1, 8, 8)

    # ------------------------------------------------------------------ geometry
    def straight(self, r: float = 0.0) -> np.ndarray:
        """All coordinates (clamp included) of the undeformed beam at hub radius r."""
        e = np.zeros(self.n_all)
        x = r + self.h * np.arange(self.n_el + 1)
        e[0::4] = x
        e[2::4] = 1.0
        return e

    def _full(self, ef: np.ndarray, base: Base, which: int) -> np.ndarray:
        out = np.zeros(self.n_all, dtype=ef.dtype)
        out[4:] = ef
        if which == 0:
            out[0], out[2] = base.r, 1.0
        elif which == 1:
            out[0] = base.rd
        else:
            out[0] = base.rdd
        return out

    def tip_position(self, e: np.ndarray) -> tuple[float, float]:
        """Tip position (x, y) in the hub frame from free coordinates ``e``."""
        return float(e[-4]), float(e[-3])

    # ------------------------------------------------------------------ elasticity
    def elastic(self, e_all: np.ndarray, tangent: bool = True):
        """Elastic force vector (and tangent stiffness) for all coordinates."""
        P = np.lib.stride_tricks.sliding_window_view(e_all.reshape(-1, 2), (4, 2))[::2, 0]
        dN, ddN, w = self._dN, self._ddN, self._w
        a = np.einsum("gk,ekd->egd", dN, P)
        b = np.einsum("gk,ekd->egd", ddN, P)
        g = np.einsum("egd,egd->eg", a, a)
        eps = 0.5 * (g - 1.0)
        c = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
        kap = c * g**-1.5
        # gradients on the 8 element dofs (k, d) -> 2 k + d
        grad_eps = np.einsum("gk,egd->egkd", dN, a).reshape(*g.shape, 8)
        dc_da = np.stack([b[..., 1], -b[..., 0]], axis=-1)
        dc_db = np.stack([-a[..., 1], a[..., 0]], axis=-1)
        grad_c = (np.einsum("gk,egd->egkd", dN, dc_da)
                  + np.einsum("gk,egd->egkd", ddN, dc_db)).reshape(*g.shape, 8)
        grad_g = 2.0 * grad_eps
        g15, g25 = g**-1.5, g**-2.5
        grad_k = g15[..., None] * grad_c - 1.5 * (c * g25)[..., None] * grad_g
        dens = self.EA * eps[..., None] * grad_eps + self.EI * kap[..., None] * grad_k
        fe = np.einsum("g,egi->ei", w, dens)
        f = np.zeros(self.n_all)
        for e in range(self.n_el):
            f[4 * e:4 * e + 8] += fe[e]
        if not tangent:
            return f
        H_eps, H_c = self._H_eps, self._H_c
        H_g = 2.0 * H_eps
        outer = lambda u, v: np.einsum("egi,egj->egij", u, v)  # noqa: E731
        H_k = (g15[..., None, None] * H_c[None]
               - 1.5 * g25[..., None, None] * (outer(grad_c, grad_g) + outer(grad_g, grad_c))
               + 3.75 * (c * g**-3.5)[..., None, None] * outer(grad_g, grad_g)
               - 1.5 * (c * g25)[..., None, None] * H_g[None])
        Ht = (self.EA * (outer(grad_eps, grad_eps) + eps[..., None, None] * H_eps[None])
              + self.EI * (outer(grad_k, grad_k) + kap[..., None, None] * H_k))
        Ke = np.einsum("g,egij->eij", w, Ht)
        K = np.zeros((self.n_all, self.n_all))
        for e in range(self.n_el):
            K[4 * e:4 * e + 8, 4 * e:4 * e + 8] += Ke[e]
        return f, K

    # ------------------------------------------------------------------ tip link
    def _link_force(self, z: np.ndarray, base: Base) -> np.ndarray:
        """Generalised inertia force of the tip link on the last node's (p, s), from the rows
        z = (p, s, p', s', p'', s'') (12 rows, real or complex; columns are evaluated
        independently)."""
        tk = self.tip
        px, py, sx, sy, vx, vy, sdx, sdy, ax, ay, sddx, sddy = z
        W, Wd = base.thd, base.thdd
        g = sx * sx + sy * sy
        n = np.sqrt(g)
        tx, ty = sx / n, sy / n
        cq, sq = math.cos(tk.angle), math.sin(tk.angle)
        ex, ey = cq * tx - sq * ty, sq * tx + cq * ty  # link axis; its normal is (-ey, ex)
        cross_d = sx * sdy - sy * sdx
        phid = cross_d / g
        phidd = (sx * sddy - sy * sddx) / g - 2.0 * cross_d * (sx * sdx + sy * sdy) / (g * g)
        c = tk.com
        pcx, pcy = px + c * ex, py + c * ey
        vcx, vcy = vx - c * phid * ey, vy + c * phid * ex
        acx = ax - c * phidd * ey - c * phid**2 * ex - 2 * W * vcy - Wd * pcy - W**2 * pcx
        acy = ay + c * phidd * ex - c * phid**2 * ey + 2 * W * vcx + Wd * pcx - W**2 * pcy
        alpha = Wd + phidd
        k = (tk.mass * c * (-acx * ey + acy * ex) + tk.inertia * alpha) / g
        return np.array([tk.mass * acx, tk.mass * acy, -k * sy, k * sx])

    def _link(self, e_all, v_all, a_all, base: Base, jac: bool):
        z = np.concatenate([e_all[-4:], v_all[-4:], a_all[-4:]])
        if not jac:
            return self._link_force(z, base), None
        hstep = 1e-30
        zc = np.repeat(z[:, None], 13, axis=1).astype(complex)
        zc[np.arange(12), np.arange(12)] += 1j * hstep
        out = self._link_force(zc, base)
        return out[:, 12].real, out[:, :12].imag / hstep

    # ------------------------------------------------------------------ equations
    def residual(self, ef, vf, af, base: Base, jac: bool = True):
        """Equations of motion R(e, e', e'') = 0 on the free coordinates, and optionally the
        Jacobians (dR/de'', dR/de', dR/de)."""
        e, v, a = self._full(ef, base, 0), self._full(vf, base, 1), self._full(af, base, 2)
        W, Wd = base.thd, base.thdd
        inert = self.M @ a + 2 * W * (self.MJ @ v) + Wd * (self.MJ @ e) - W**2 * (self.M @ e)
        if jac:
            f_el, K_el = self.elastic(e, True)
        else:
            f_el = self.elastic(e, False)
        R = inert + f_el
        if self.tip is not None:
            F, Jz = self._link(e, v, a, base, jac)
            R[-4:] += F
        R = R[4:]
        if not jac:
            return R
        fr = slice(4, None)
        Ma = self.M[fr, fr].copy()
        Cv = 2 * W * self.MJ[fr, fr]
        Ke = K_el[fr, fr] + Wd * self.MJ[fr, fr] - W**2 * self.M[fr, fr]
        if self.tip is not None:
            Ke[-4:, -4:] += Jz[:, 0:4]
            Cv[-4:, -4:] += Jz[:, 4:8]
            Ma[-4:, -4:] += Jz[:, 8:12]
        return R, Ma, Cv, Ke

    @_one_thread
    def equilibrium(self, base: Base, tol: float = 1e-13, max_iter: int = 60, *,
                    quasi_static: bool = False) -> np.ndarray:
        """Steady state in the hub frame for constant slew rate (thdd = rd = rdd = 0); with
        ``quasi_static`` the beam at rest in equilibrium with the inertia loads of any base
        state (d'Alembert: R(e, 0, 0) = 0)."""
        if not quasi_static and (base.thdd or base.rd or base.rdd):
            raise ValueError("equilibrium needs a steady base (thdd = rd = rdd = 0)")
        e = self.straight(base.r)[4:]
        z = np.zeros(self.n)
        for _ in range(max_iter):
            R, _, _, K = self.residual(e, z, z, base)
            de = np.linalg.solve(K, -R)
            e = e + de
            if np.max(np.abs(de)) < tol * max(1.0, self.L):
                return e
        raise RuntimeError("equilibrium: Newton did not converge")

    @_one_thread
    def rotating_eigenvalues(self, base: Base) -> tuple[np.ndarray, np.ndarray]:
        """Eigenvalues (1/s) of the motion about the steady state in the hub frame, sorted by
        modulus, and the equilibrium."""
        e0 = self.equilibrium(base)
        z = np.zeros(self.n)
        _, Ma, C, K = self.residual(e0, z, z, base)
        n = self.n
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(Ma, K), -np.linalg.solve(Ma, C)]])
        lam = eig(A, right=False)
        return lam[np.argsort(np.abs(lam))], e0

    def first_frequency(self, base: Base) -> float:
        """Lowest oscillation frequency (rad/s) about the steady state in the hub frame;
        raises if any eigenvalue has a positive real part (divergence)."""
        lam, _ = self.rotating_eigenvalues(base)
        scale = np.max(np.abs(lam))
        if np.max(lam.real) > 1e-9 * scale:
            raise RuntimeError(f"unstable steady state: eigenvalue {lam[np.argmax(lam.real)]}")
        osc = np.abs(lam.imag[lam.imag > 0])
        return float(np.min(osc))

    @_one_thread
    def simulate(self, duration: float, dt: float, base_of_t: Callable[[float], Base], *,
                 rho_inf: float = 0.8, tol: float = 1e-12,
                 e0: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Generalized-alpha integration from rest (straight beam at r(0) unless ``e0``).

        Returns times and, in the hub frame, the tip's transverse position y_tip (m; the
        tip deflection of the material end point) and axial position x_tip (m).
        """
        am = (2 * rho_inf - 1) / (rho_inf + 1)
        af = rho_inf / (rho_inf + 1)
        gam = 0.5 + af - am
        beta = 0.25 * (gam + 0.5) ** 2
        n_steps = int(round(duration / dt))
        h = duration / n_steps
        b0 = base_of_t(0.0)
        q = self.straight(b0.r)[4:] if e0 is None else np.array(e0, float)
        v = np.zeros(self.n)
        R, Ma, _, _ = self.residual(q, v, np.zeros(self.n), b0)
        acc = np.linalg.solve(Ma, -R)
        aux = acc.copy()
        t_out = np.empty(n_steps + 1)
        y_out = np.empty(n_steps + 1)
        x_out = np.empty(n_steps + 1)
        t_out[0], (x_out[0], y_out[0]) = 0.0, self.tip_position(q)
        ca = (1 - af) / (1 - am)
        for k in range(1, n_steps + 1):
            t = k * h
            b = base_of_t(t)
            acc_new = acc.copy()
            base_aux = (af * acc - am * aux) / (1 - am)
            q_pred = q + h * v + h * h * (0.5 - beta) * aux
            v_pred = v + h * (1 - gam) * aux
            lu = None
            for it in range(30):
                aux_new = base_aux + ca * acc_new
                q_new = q_pred + h * h * beta * aux_new
                v_new = v_pred + h * gam * aux_new
                if lu is None or it % 4 == 3:
                    R, Ma, C, K = self.residual(q_new, v_new, acc_new, b)
                    lu = lu_factor(Ma + h * gam * ca * C + h * h * beta * ca * K)
                else:
                    R = self.residual(q_new, v_new, acc_new, b, jac=False)
                d = lu_solve(lu, -R)
                acc_new = acc_new + d
                # converged when the position update is below tol * L (the residual itself
                # has round-off of EA * 1e-16, far above the bending forces' resolution)
                if h * h * beta * ca * np.max(np.abs(d)) <= tol * self.L:
                    break
            else:
                raise RuntimeError(f"generalized-alpha: no convergence at t = {t:g} s")
            aux_new = base_aux + ca * acc_new
            q = q_pred + h * h * beta * aux_new
            v = v_pred + h * gam * aux_new
            acc, aux = acc_new, aux_new
            t_out[k] = t
            x_out[k], y_out[k] = self.tip_position(q)
        return {"t": t_out, "y_tip": y_out, "x_tip": x_out}
