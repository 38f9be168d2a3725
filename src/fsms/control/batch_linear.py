"""Linearised discrete-time batch closed loop: the fast engines of :mod:`fsms.control.batch`.

Per plant draw, the plant is linearised about home (``q_r = q_home``, beam undeformed, at
rest; :func:`fsms.linear.linearize` gives ``M(q0)``, ``D``, ``K``; the velocity terms
vanish to first order) with the joint *prescribed*: the input is the joint acceleration
``a`` and ``M_ff qdd_f = -M_fr a - D_f qd - K_f q``; state ``x = [q - q_home, qd]``.

The law is the coupling-momentum law in acceleration form (eq. 19) with the slow home term,
linearised on the *design* model about the same point, as ``CouplingDamping.joint_command``
is to first order: ``a = F x = C^+ g phi_d^T M_ff qd_f - P (k_home^2 (q_r - q_home) +
2 k_home qd_r)`` with the coupling ``C = phi_d^T M_fr`` at home (``phi_d^T h_f`` is second
order).  ``closed_loop`` and the nonlinear kernel evaluate it continuously (at every RK
stage; no computation delay), so two discretisations are offered, both exact (matrix
exponentials, ZOH) and both stepped sample by sample, never with powers of a matrix:

* ``engine='linear'``: the law acting continuously, as in ``closed_loop``.  Per system
  ``Phi = exp((A + B F) dt)`` and ``Gam = int_0^dt exp((A + B F) s) B ds`` (a compiled
  scaling-and-squaring Taylor series); ``x_{k+1} = (Phi - Gam F) x_k + Gam sat(F x_k)``,
  which is ``Phi x_k`` while nothing saturates and holds the limit's deficit over the
  sample when something does.  Agrees with the nonlinear kernel to the linearisation
  error (tests/test_control_batch_linear.py).
* ``engine='linear-sampled'``: a digital controller: ``a_k = sat(F x_k)`` held over the
  sample, ``x_{k+1} = Ad x_k + Bd a_k`` with the plant's ZOH pair per draw.  The held
  first sample after the impulse kicks the joint: peaks ~1-4 % above the continuous law's
  at 1 kHz, and the mode-energy zeta fit up to ~10 % off; the eigenvalues of mode 1 move
  by ~g dt / 2 relative.

Every sample the law's acceleration goes through the joint limits
(:func:`fsms.control.batch.batch_limits`; the nonlinear kernel's ``saturate`` and
``torque_limit``): rate one sample ahead, acceleration, then the torque ``Tx x + Tu a``
that realises it.  A torque-saturated sample steps the *torque-driven* plant (``Af``,
``Bf``, ZOH per draw) with the limit torque held, which is what the actuator does -- a
held acceleration there would feed the joint's fast reaction back sampled and diverge.
The summary numbers are the nonlinear kernel's (:data:`fsms.control.batch.METRICS`).

The kernel is generated per state size and steps blocks of :data:`LANES` systems side by
side (SIMD across systems), ``prange`` over blocks (docs/decisions.md, TUNE2).
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from scipy.linalg import expm

from ..linear import LinearModel
from .batch import SHARED_SOURCE, BatchSystems, load_kernel

__all__ = ["LinearBatch", "discrete_closed_loop", "run_linear"]


class LinearBatch:
    """Per-draw matrices of the linear engine (index ``d``), state ``x = [q - q_home, qd]``.

    ``A (ND, S, S)``, ``B (ND, S)``: the continuous plant (S = 2N), joint acceleration
    prescribed; ``F0``, ``F1 (ND, S)``: the law ``a = (F0 + g F1) x``; ``Tx``, ``Tu``:
    joint torque ``Tx x + Tu a``; ``Af``, ``Bf``: the plant with the joint driven by a
    torque instead (``x' = Af x + Bf tau``, what a torque-saturated joint does);
    ``Eq (ND, NM)``: locked mode 1 of the plant, ``eta = Eq q_f``; ``x0 (ND, S)``: initial
    deviations from home.
    """

    def __init__(self, s: BatchSystems):
        if s.M_plant is None or s.M_design is None:
            raise ValueError("the linear engine needs the mass matrices at home "
                             "(pack the systems with batch_systems)")
        n, nd = s.model.n, s.n_draws
        S = 2 * n
        self.A = np.zeros((nd, S, S))
        self.B = np.zeros((nd, S))
        self.Tx = np.zeros((nd, S))
        self.Tu = np.zeros(nd)
        self.F0 = np.zeros((nd, S))
        self.F1 = np.zeros((nd, S))
        self.Af = np.zeros((nd, S, S))
        self.Bf = np.zeros((nd, S))
        self.Eq = np.zeros((nd, n - 1))
        self.x0 = np.array(s.x0, float)
        self.x0[:, 0] -= s.q_home
        self.w1 = np.asarray(s.omega1, float)
        kh = float(s.k_home)
        for d in range(nd):
            M = s.M_plant[d].reshape(n, n)
            K = s.K[d].reshape(n, n)
            D = s.D[d].reshape(n, n)
            Minv_ff = np.linalg.inv(M[1:, 1:])
            A, B = self.A[d], self.B[d]
            A[:n, n:] = np.eye(n)
            A[n + 1:, :n] = -Minv_ff @ K[1:, :]
            A[n + 1:, n:] = -Minv_ff @ D[1:, :]
            B[n] = 1.0
            B[n + 1:] = -Minv_ff @ M[1:, 0]
            # torque realising the motion: joint row of M qdd + D qd + K q = B tau
            self.Tx[d] = (M[0] @ A[n:, :] + np.concatenate([K[0], D[0]])) / s.B[d]
            self.Tu[d] = (M[0] @ B[n:]) / s.B[d]
            # the same equations with the joint torque as the input (torque on the joint
            # row only, as the prescribed rows above have it)
            Bt = np.zeros((n, 1))
            Bt[0, 0] = s.B[d]
            self.Af[d], Bf = LinearModel(s.model.dofs, np.zeros(n), M, D, K, Bt,
                                         "free").state_space()
            self.Bf[d] = Bf[:, 0]
            self.Eq[d] = s.phi_plant[d] @ M[1:, 1:]
            # the law on the design model at home (CouplingDamping.joint_command, 1st order)
            Mc = s.M_design[d].reshape(n, n)
            phc, lam = s.phi_design[d], float(s.lam[d])
            c = float(phc @ Mc[1:, 0])
            lam2 = lam * lam * (1.0 - (c / lam) ** 2) if abs(c) < lam else 0.0
            ci = c / (c * c + lam2)
            P = 1.0 - ci * c
            if abs(P) <= 1e-9:
                P = 1.0
            self.F0[d, 0] = -P * kh * kh
            self.F0[d, n] = -2.0 * P * kh
            self.F1[d, n + 1:] = ci * (phc @ Mc[1:, 1:])

    def sampled(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """ZOH plant per draw: ``x_{k+1} = Ad x_k + Bd a_k`` (a held over the sample)."""
        return _zoh(self.A, self.B, dt)

    def torque_driven(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """ZOH of the torque-driven plant per draw (the torque held over the sample)."""
        return _zoh(self.Af, self.Bf, dt)

    def continuous(self, gains, draw, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Per system, the law acting continuously: ``Phi = exp((A + B F) dt)``, ``Gam =
        int_0^dt exp((A + B F) s) B ds``, returned as ``(Phi - Gam F, Gam)`` so that
        ``x_{k+1} = (Phi - Gam F) x_k + Gam sat(F x_k)`` is exact (``Phi x_k``) while
        nothing saturates and holds the saturation's deficit over the sample otherwise."""
        return _module(self.B.shape[1] // 2).closed_loop_zoh(
            self.A, self.B, self.F0, self.F1, np.ascontiguousarray(gains, float),
            np.ascontiguousarray(draw, np.int64), float(dt))


def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    nd, S = B.shape
    Ad, Bd = np.zeros((nd, S, S)), np.zeros((nd, S))
    for d in range(nd):
        aug = np.zeros((S + 1, S + 1))
        aug[:S, :S], aug[:S, S] = A[d], B[d]
        E = expm(aug * dt)
        Ad[d], Bd[d] = E[:S, :S], E[:S, S]
    return Ad, Bd


def discrete_closed_loop(s: BatchSystems, gain: float, draw: int = 0, dt: float = 1e-3,
                         sampled: bool = False) -> np.ndarray:
    """The closed-loop matrix ``Phi`` of one system, ``x_{k+1} = Phi x_k`` while nothing
    saturates (``x = [q - q_home, qd]``): the law acting continuously (``engine='linear'``)
    or sampled with ZOH (``'linear-sampled'``)."""
    lb = LinearBatch(s)
    F = lb.F0[draw] + float(gain) * lb.F1[draw]
    if sampled:
        Ad, Bd = lb.sampled(dt)
        return Ad[draw] + np.outer(Bd[draw], F)
    Ad, Bd = lb.continuous([float(gain)], [draw], dt)
    return Ad[0] + np.outer(Bd[0], F)


_KERNEL = '''
@njit(cache=True)
def _matmul(A, B, C):
    for i in range(S + 1):
        for j in range(S + 1):
            v = 0.0
            for k in range(S + 1):
                v += A[i, k] * B[k, j]
            C[i, j] = v


@njit(cache=True)
def _expm(X):
    \"\"\"exp(X) for the small matrices of the batch: balanced by powers of 2 (Parlett and
    Reinsch; exp(D^-1 X D) = D^-1 exp(X) D), scaled by 2^-s to ||.||_1 <= 1/4, a Taylor
    series of 13 terms (truncation below 1e-19 relative), squared s times.\"\"\"
    n = S + 1
    Y = X.copy()
    d = np.ones(n)
    for _ in range(10):
        done = True
        for i in range(n):
            c = 0.0
            r = 0.0
            for j in range(n):
                if j != i:
                    c += abs(Y[j, i])
                    r += abs(Y[i, j])
            if c == 0.0 or r == 0.0:
                continue
            tot = c + r
            f = 1.0
            while c < 0.5 * r:
                c *= 2.0
                r *= 0.5
                f *= 2.0
            while c >= 2.0 * r:
                c *= 0.5
                r *= 2.0
                f *= 0.5
            if c + r < 0.95 * tot:
                done = False
                d[i] *= f
                for j in range(n):
                    Y[j, i] *= f
                    Y[i, j] /= f
        if done:
            break
    nrm = 0.0
    for j in range(n):
        c = 0.0
        for i in range(n):
            c += abs(Y[i, j])
        nrm = max(nrm, c)
    sq = 0
    while nrm > 0.25 and sq < 1100:
        nrm *= 0.5
        sq += 1
    Y *= 0.5 ** sq
    E = np.eye(n)
    T = np.empty((n, n))
    for k in range(13, 0, -1):  # Horner: I + Y/1 (I + Y/2 (I + ...))
        _matmul(Y, E, T)
        for i in range(n):
            for j in range(n):
                E[i, j] = T[i, j] / k + (1.0 if i == j else 0.0)
    for _ in range(sq):
        _matmul(E, E, T)
        E[:, :] = T
    for i in range(n):
        for j in range(n):
            E[i, j] *= d[i] / d[j]
    return E


@njit(parallel=True, cache=True)
def closed_loop_zoh(A, B, F0, F1, gains, draw, dt):
    nb = gains.shape[0]
    Ad = np.empty((nb, S, S))
    Bd = np.empty((nb, S))
    for b in prange(nb):
        d = draw[b]
        F = F0[d] + gains[b] * F1[d]
        aug = np.zeros((S + 1, S + 1))
        for i in range(S):
            for j in range(S):
                aug[i, j] = (A[d, i, j] + B[d, i] * F[j]) * dt
            aug[i, S] = B[d, i] * dt
        E = _expm(aug)
        for i in range(S):
            Bd[b, i] = E[i, S]
            for j in range(S):
                Ad[b, i, j] = E[i, j] - E[i, S] * F[j]
    return Ad, Bd


# fastmath without nnan/ninf: the kernel must see a diverging system's NaN/inf
@njit(parallel=True, fastmath={"nsz", "arcp", "contract", "afn", "reassoc"}, cache=True)
def run_linear(draw, mat, gains, AD, BD, AF, BF, F0, F1, TX, TU, EQ, W1, X0, QH, dt, nsteps,
               every, lim, out, rec):
    nb = gains.shape[0]
    nrec = rec.shape[0]
    tmax = lim[2]
    for blk in prange((nb + L - 1) // L):
        b0 = blk * L
        W = np.zeros(NW * L)
        for l in range(L):
            b = b0 + l
            if b < nb:
                d = draw[b]
                m = mat[b]
                for i in range(S):
                    for j in range(S):
                        W[(i * S + j) * L + l] = AD[m, i, j]
                        W[(RAF + i * S + j) * L + l] = AF[d, i, j]
                    W[(RB + i) * L + l] = BD[m, i]
                    W[(RBF + i) * L + l] = BF[d, i]
                    W[(RF + i) * L + l] = F0[d, i] + gains[b] * F1[d, i]
                    W[(RT + i) * L + l] = TX[d, i]
                    W[(RX + i) * L + l] = X0[d, i]
                for k in range(S // 2 - 1):
                    W[(RQ + k) * L + l] = EQ[d, k]
                W[RTU * L + l] = TU[d]
                W[RW1 * L + l] = W1[d]
                W[ROK * L + l] = 1.0
                W[RFON * L + l] = 1.0
                W[RNE * L + l] = nsteps
        ce = 1
        for n in range(nsteps + 1):
            if b0 < nrec:
                for l in range(min(L, nrec - b0)):
                    bl = b0 + l
                    for i in range(S):
                        rec[bl, n, i] = W[(RX + i) * L + l]
                    rec[bl, n, 0] += QH[draw[bl]]
            ce -= 1
            if ce == 0 or n == nsteps:
                ce = every
                t = n * dt
                for l in range(L):
@XLOAD@
                    eta = @ETA@
                    etad = @ETAD@
                    w1 = W[RW1 * L + l]
                    e = 0.5 * (etad * etad + w1 * w1 * eta * eta)
                    if W[ROK * L + l] > 0.0:
                        if e < np.inf and abs(@XSUM@) < np.inf:
                            if n == 0:
                                W[RE0 * L + l] = e
                            W[RE1 * L + l] = e
                            (W[RFIT * L + l], W[(RFIT + 1) * L + l], W[(RFIT + 2) * L + l],
                             W[(RFIT + 3) * L + l], W[(RFIT + 4) * L + l],
                             W[RFON * L + l]) = fit_add(
                                W[RFIT * L + l], W[(RFIT + 1) * L + l], W[(RFIT + 2) * L + l],
                                W[(RFIT + 3) * L + l], W[(RFIT + 4) * L + l], W[RFON * L + l],
                                t, e, W[RE0 * L + l])
                        else:  # stop the system: its state frozen at zero
                            W[ROK * L + l] = 0.0
                            W[RNE * L + l] = n
                            for i in range(S):
                                W[(RX + i) * L + l] = 0.0
            if tmax < np.inf:  # a torque-saturated sample steps the torque-driven plant
                for l in range(L):
@XLOAD@
@PLOAD@
@PLOADF@
@LIMIT@
@STEPT@
            else:
                for l in range(L):
@XLOAD@
@PLOAD@
@LIMIT@
@STEP@
        for l in range(L):
            b = b0 + l
            if b < nb:
                st = W[RFIT * L + l]
                sy = W[(RFIT + 1) * L + l]
                stt = W[(RFIT + 2) * L + l]
                sty = W[(RFIT + 3) * L + l]
                ns = W[(RFIT + 4) * L + l]
                summary(out[b], W[ROK * L + l], fit_zeta(st, sy, stt, sty, ns, W[RW1 * L + l]),
                        W[RE0 * L + l], W[RE1 * L + l], W[RPK * L + l], W[(RPK + 1) * L + l],
                        W[(RPK + 2) * L + l], W[(RPK + 3) * L + l],
                        W[RNS * L + l] / (W[RNE * L + l] + 1.0))
    return 0
'''


#: systems per lane block: the kernel steps L systems side by side (SIMD across systems)
LANES = 16


def _source(n: int, lanes: int = LANES) -> str:
    """The kernel for N = n coordinates (S = 2n states).  A block of ``lanes`` systems
    lives in one flat work array ``W[row * L + lane]`` (every row a matrix entry, state or
    accumulator, compile-time offsets), so the loops over lanes vectorise."""
    S, nm = 2 * n, n - 1
    x = [f"x{i}" for i in range(S)]
    rows: dict[str, int] = {}
    at = S * S  # rows 0..S*S-1: Ad
    for name, size in (("RAF", S * S), ("RB", S), ("RBF", S), ("RF", S), ("RT", S), ("RX", S),
                       ("RQ", nm), ("RTU", 1), ("RW1", 1), ("ROK", 1), ("RNE", 1), ("RE0", 1),
                       ("RE1", 1), ("RFIT", 5), ("RFON", 1), ("RNS", 1), ("RPK", 4)):
        rows[name] = at
        at += size
    ind = " " * 20

    def w(row: int) -> str:
        return f"W[{row} * L + l]"

    def dot(coef, names):
        return " + ".join(f"{coef(i)} * {v}" for i, v in enumerate(names))

    def lines(items):
        return "\n".join(ind + t for t in items)

    xload = lines(f"x{i} = {w(rows['RX'] + i)}" for i in range(S))
    par = [f"a{i}_{j} = {w(i * S + j)}" for i in range(S) for j in range(S)]
    par += [f"c{i} = {w(rows['RB'] + i)}" for i in range(S)]
    par += [f"f{i} = {w(rows['RF'] + i)}" for i in range(S)]
    par += [f"t{i} = {w(rows['RT'] + i)}" for i in range(S)]
    par.append(f"tu = {w(rows['RTU'])}")
    parf = [f"h{i}_{j} = {w(rows['RAF'] + i * S + j)}" for i in range(S) for j in range(S)]
    parf += [f"e{i} = {w(rows['RBF'] + i)}" for i in range(S)]
    limit = [f"u = {dot(lambda i: f'f{i}', x)}",
             f"tau0 = {dot(lambda i: f't{i}', x)}",
             f"a0 = saturate(u, x{n}, lim, dt)",
             "a, tau = torque_limit(a0, tau0, tu, tmax)",
             f"{w(rows['RNS'])} += 1.0 if a != u else 0.0",
             f"{w(rows['RPK'])} = max({w(rows['RPK'])}, abs(x0))",
             f"{w(rows['RPK'] + 1)} = max({w(rows['RPK'] + 1)}, abs(x{n}))",
             f"{w(rows['RPK'] + 2)} = max({w(rows['RPK'] + 2)}, abs(a))",
             f"{w(rows['RPK'] + 3)} = max({w(rows['RPK'] + 3)}, abs(tau))"]
    law = [" + ".join(f"a{i}_{j} * x{j}" for j in range(S)) + f" + c{i} * a" for i in range(S)]
    free = [" + ".join(f"h{i}_{j} * x{j}" for j in range(S)) + f" + e{i} * tau"
            for i in range(S)]
    step = [f"{w(rows['RX'] + i)} = {law[i]}" for i in range(S)]
    stept = [f"{w(rows['RX'] + i)} = ({free[i]}) if a != a0 else ({law[i]})"
             for i in range(S)]
    src = _KERNEL
    for key, val in (("@XLOAD@\n@PLOAD@", xload + "\n" + lines(par)),
                     ("@PLOADF@", lines(parf)), ("@LIMIT@", lines(limit)),
                     ("@STEPT@", lines(stept)), ("@STEP@", lines(step)),
                     ("@XLOAD@", xload),
                     ("@ETA@", dot(lambda i: w(rows["RQ"] + i), x[1:n])),
                     ("@ETAD@", dot(lambda i: w(rows["RQ"] + i), x[n + 1:])),
                     ("@XSUM@", " + ".join(x))):
        src = src.replace(key, val)
    consts = [f"L = {lanes}", f"S = {S}", f"NW = {at}"] + [f"{k} = {v}" for k, v in rows.items()]
    header = "\n".join(["# generated by fsms.control.batch_linear; do not edit", "",
                        "import numpy as np", "from numba import njit, prange", ""] + consts)
    return header + "\n" + SHARED_SOURCE + "\n\n" + src


def _module(n: int) -> ModuleType:
    return load_kernel(_source(n), "fsms_batch_linear")


def run_linear(s: BatchSystems, gains: np.ndarray, draw: np.ndarray, dt: float, nsteps: int,
               every: int, lim: np.ndarray, out: np.ndarray, rec: np.ndarray, *,
               sampled: bool = False) -> None:
    """Fill ``out`` (B, len(METRICS)) and ``rec`` (called by ``simulate_batch``)."""
    lb = LinearBatch(s)
    if sampled:
        Ad, Bd = lb.sampled(dt)
        mat = draw
    else:
        Ad, Bd = lb.continuous(gains, draw, dt)
        mat = np.arange(gains.size, dtype=np.int64)
    Af, Bf = lb.torque_driven(dt)
    _module(s.model.n).run_linear(draw, mat, gains, Ad, Bd, Af, Bf, lb.F0, lb.F1, lb.Tx, lb.Tu,
                                  lb.Eq, lb.w1, lb.x0, np.asarray(s.q_home, float), dt,
                                  nsteps, every, lim, out, rec)
