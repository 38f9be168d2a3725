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

The kernel (:func:`kernel`: the template :mod:`.kernels.linear` after a generated part
with the per-sample step unrolled for the state size, :func:`generated_part`) steps blocks
of :data:`LANES` systems side by side (SIMD across systems); ranges of blocks run on
threads (docs/decisions.md, TUNE2, BATCH3).
"""

from __future__ import annotations

from importlib import resources
from types import ModuleType

import numpy as np

from ...errors import InputError
from ...jit.modules import cold_functions, compile_notice, load_generated
from ...lti import zoh
from ...lti.linearization import LinearModel
from ..dls import dls_inverse_1
from .kernels.layout import LANES, row_layout
from .ranges import Ranges
from .systems import BatchSystems

__all__ = ["LANES", "LinearBatch", "discrete_closed_loop", "generated_part", "kernel",
           "kernel_source", "run_linear"]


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
            raise InputError("the linear engine needs the mass matrices at home "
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
            ci, P = dls_inverse_1(float(phc @ Mc[1:, 0]), lam)
            self.F0[d, 0] = -P * kh * kh
            self.F0[d, n] = -2.0 * P * kh
            self.F1[d, n + 1:] = ci * (phc @ Mc[1:, 1:])

    def sampled(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """ZOH plant per draw: ``x_{k+1} = Ad x_k + Bd a_k`` (a held over the sample)."""
        return zoh(self.A, self.B, dt)

    def torque_driven(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """ZOH of the torque-driven plant per draw (the torque held over the sample)."""
        return zoh(self.Af, self.Bf, dt)

    def continuous(self, gains, draw, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Per system, the law acting continuously: ``Phi = exp((A + B F) dt)``, ``Gam =
        int_0^dt exp((A + B F) s) B ds``, returned as ``(Phi - Gam F, Gam)`` so that
        ``x_{k+1} = (Phi - Gam F) x_k + Gam sat(F x_k)`` is exact (``Phi x_k``) while
        nothing saturates and holds the saturation's deficit over the sample otherwise."""
        return kernel(self.B.shape[1] // 2).closed_loop_zoh(
            self.A, self.B, self.F0, self.F1, np.ascontiguousarray(gains, float),
            np.ascontiguousarray(draw, np.int64), float(dt))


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


def _step_source(name: str, S: int, rows: dict[str, int], torque_driven: bool) -> str:
    """One sample of every lane of a block, with the lane's matrices in scalar locals:
    the law ``u = F x`` through the joint limits, the saturated-sample count, the peaks,
    and ``x <- Ad x + Bd a`` (``torque_driven``: a lane at its torque limit steps
    ``x <- Af x + Bf tau`` instead)."""
    n = S // 2

    def w(row: int) -> str:
        return f"W[{row} * L + l]"

    def dot(coef: str) -> str:
        return " + ".join(f"{coef}{i} * x{i}" for i in range(S))

    body = [f"x{i} = {w(rows['RX'] + i)}" for i in range(S)]
    body += [f"a{i}_{j} = {w(i * S + j)}" for i in range(S) for j in range(S)]
    body += [f"{c}{i} = {w(rows[r] + i)}" for c, r in (("c", "RB"), ("f", "RF"), ("t", "RT"))
             for i in range(S)]
    body.append(f"tu = {w(rows['RTU'])}")
    if torque_driven:
        body += [f"h{i}_{j} = {w(rows['RAF'] + i * S + j)}" for i in range(S)
                 for j in range(S)]
        body += [f"e{i} = {w(rows['RBF'] + i)}" for i in range(S)]
    body += [f"u = {dot('f')}", f"tau0 = {dot('t')}", f"a0 = saturate(u, x{n}, rate, accel, dt)",
             "a, tau = torque_limit(a0, tau0, tu, tmax)",
             f"{w(rows['RNS'])} += 1.0 if a != u else 0.0"]
    body += [f"{w(rows['RPK'] + k)} = max({w(rows['RPK'] + k)}, abs({v}))"
             for k, v in enumerate(("x0", f"x{n}", "a", "tau"))]
    for i in range(S):
        law = " + ".join(f"a{i}_{j} * x{j}" for j in range(S)) + f" + c{i} * a"
        if torque_driven:
            free = " + ".join(f"h{i}_{j} * x{j}" for j in range(S)) + f" + e{i} * tau"
            body.append(f"{w(rows['RX'] + i)} = ({free}) if a != a0 else ({law})")
        else:
            body.append(f"{w(rows['RX'] + i)} = {law}")
    head = ['@njit(inline="always")', f"def {name}(W, rate, accel, dt, tmax):",
            "    for l in range(L):"]
    return "\n".join(head + ["        " + t for t in body])


def generated_part(n: int, lanes: int = LANES) -> str:
    """The per-structure part of the linear kernel for ``n`` coordinates (``S = 2 n``
    states): the sizes and the block steps unrolled for them."""
    S = 2 * n
    rows = row_layout(S)
    return "\n".join([
        f"# generated by fsms.control.batch.linear: the {S}-state part of the linear batch",
        "# kernel, followed by the template fsms/control/batch/kernels/linear.py; do not edit",
        "from fsms.control.batch.kernels.common import saturate, torque_limit",
        "from fsms.jit.backend import njit", "", f"L = {lanes}", f"S = {S}", "", "",
        _step_source("step", S, rows, False), "", "", _step_source("step_torque", S, rows, True)])


def kernel_source(n: int, lanes: int = LANES) -> str:
    """The full text of the linear kernel module for ``n`` coordinates."""
    template = resources.files("fsms.control.batch.kernels").joinpath("linear.py")
    return generated_part(n, lanes) + "\n\n\n" + template.read_text("utf-8")


def kernel(n: int) -> ModuleType:
    """The compiled linear kernel module for ``n`` coordinates (loaded once per process)."""
    return load_generated("batch_linear", kernel_source(n), label=f"{2 * n}-state linear batch")


def run_linear(s: BatchSystems, gains: np.ndarray, draw: np.ndarray, dt: float, nsteps: int,
               every: int, lim: np.ndarray, out: np.ndarray, rec: np.ndarray, ranges: Ranges, *,
               sampled: bool = False) -> None:
    """Fill ``out`` (B, len(METRICS)) and ``rec`` (called by ``simulate_batch``), systems
    ``a:b`` of each range of ``ranges`` on its own thread."""
    lb = LinearBatch(s)
    mod = kernel(s.model.n)
    Af, Bf = lb.torque_driven(dt)
    if sampled:
        Ad, Bd = lb.sampled(dt)
    qh = np.asarray(s.q_home, float)

    def run(a: int, b: int) -> None:
        if sampled:
            ad, bd, mat = Ad, Bd, draw[a:b]
        else:  # one closed-loop pair per system of the range
            ad, bd = mod.closed_loop_zoh(lb.A, lb.B, lb.F0, lb.F1, gains[a:b], draw[a:b], dt)
            mat = np.arange(b - a, dtype=np.int64)
        mod.run_linear(draw[a:b], mat, gains[a:b], ad, bd, Af, Bf, lb.F0, lb.F1, lb.Tx, lb.Tu,
                       lb.Eq, lb.w1, lb.x0, qh, dt, nsteps, every, lim, out[a:b], rec[a:b])

    names = ("run_linear",) if sampled else ("run_linear", "closed_loop_zoh")
    cold = cold_functions(mod, names)
    with compile_notice(f"{2 * s.model.n}-state linear batch ({', '.join(cold)})",
                        kind="batch_linear", cold=bool(cold)):
        ranges.run(run)
