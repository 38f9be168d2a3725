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

from .errors import InputError
from .model.compile import NumericModel
from .model.damping import undamped_modes
from .names import canonical, rate_name
from .names import unit as signal_unit

__all__ = ["JOINT_CONDITIONS", "LinearModel", "Modes", "linearize", "modes", "steady_state"]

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


def _check_q0(model: NumericModel, q0) -> np.ndarray:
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


def _spin_base(model: NumericModel, spin: float) -> np.ndarray:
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
    q = _check_q0(model, q0).copy()
    spin = _check_spin(model, spin)
    nl, n = model.n_links, model.n
    if spin == 0.0:
        return q, np.zeros(nl)
    base = _spin_base(model, spin)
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
    q0 = _check_q0(model, q0)
    spin = _check_spin(model, spin)
    if spin != 0.0:
        q0, _ = steady_state(model, q0, spin)
    M, D, K, B = model.mass_matrix(q0), np.array(model.D), np.array(model.K), np.array(model.B)
    if spin != 0.0:
        base = _spin_base(model, spin)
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


# ---------------------------------------------- plant: servo + mechanism + sensors

PLANT_INPUTS = ("Va", "torque", "base_radial", "base_slew")
PLANT_OUTPUTS = ("pot", "acc", "gauge", "strain", "tip_displacement", "tip_acceleration", "q_r1",
                 "torque")  # names and units: fsms.names
_INPUT_UNITS = {name: signal_unit(name) for name in PLANT_INPUTS}
_OUTPUT_UNITS = {name: signal_unit(name) for name in PLANT_OUTPUTS}


def _output_rows(model: NumericModel, q0: np.ndarray, names: tuple[str, ...], base=None):
    """Linear maps of model outputs about (q0, qd = qdd = 0, ``base``: the steady base
    state, default at rest): y ~ Cq dq + Cqd dqd + Cqdd dqdd, from the symbolic output
    Jacobians."""
    J = model.output_jacobians(q0, base=base)
    return tuple(np.array([J[name][k] for name in names]) for k in range(3))


def plant(model: NumericModel, q0=None, *, spin: float = 0.0):
    """Linear model of servo + mechanism + sensors about ``(q0, qd = 0)``, base at rest
    (or, with ``spin`` in rad/s, about the steady state at that slew rate, joints held at
    q0: see :func:`linearize`).

    Returns a python-control ``StateSpace`` with inputs ``Va`` (servo reference, V; only if
    the rig has a ``[servo]``), ``torque`` (external torque on joint 1, N m), ``base_radial``
    (macro radial acceleration, m/s^2) and ``base_slew`` (slew acceleration, rad/s^2), and
    outputs ``pot``, ``acc``, ``gauge`` (sensor voltages, V), ``strain``, ``tip`` (m),
    ``tip_acceleration`` (m/s^2), ``q_r1`` (rad) and ``torque`` (servo torque on joint 1).
    Sensor transport delay is not included (see :func:`transfer_function`).
    """
    import control

    from .actuators import joint_additions, servo_linear
    from .sensors import acc_filter

    params = model.params
    servo, sensors = params.servo, params.sensors
    lin = linearize(model, q0, "free", spin=spin)
    q0v = np.asarray(lin.q0)
    n, nl = model.n, model.n_links
    M, D, K, B = (np.array(a) for a in (lin.M, lin.D, lin.K, lin.B))
    j_add, b_add = joint_additions(servo)
    M[0, 0] += j_add
    D[0, 0] += b_add
    b0 = B[:, 0]
    base_cols = np.zeros((n, 2))
    steady = None
    if model.has_base_motion:
        steady = _spin_base(model, lin.spin)
        zero = np.zeros(n)
        f0 = model.base_forcing(q0v, zero, steady) if lin.spin else 0.0
        for k, idx in enumerate((2, 4)):  # rddot, thddot: f_base is affine in them
            b = steady.copy()
            b[idx] = 1.0
            base_cols[:, k] = model.base_forcing(q0v, zero, b) - f0
    sl = servo_linear(servo) if servo is not None else None
    ns = 0 if sl is None else len(sl.names)
    Aa, Ba, Ca, Da = acc_filter(sensors)
    na = Aa.shape[0]
    Minv = np.linalg.inv(M)
    # joint torque tau = cs xs + dv Va + dw qd_r1 enters as b0 * tau
    N = 2 * n + ns + na
    A = np.zeros((N, N))
    Bm = np.zeros((N, 4))
    iq, iqd, isv, iac = slice(0, n), slice(n, 2 * n), slice(2 * n, 2 * n + ns), \
        slice(2 * n + ns, N)
    A[iq, iqd] = np.eye(n)
    # accelerations: qdd = Minv (-K q - D qd + b0 tau + b0 torque + base)
    A[iqd, iq] = -Minv @ K
    A[iqd, iqd] = -Minv @ D
    Bm[iqd, 1] = Minv @ b0
    Bm[iqd, 2:4] = Minv @ base_cols
    tau_x = np.zeros(N)  # tau as a function of the state
    tau_va = 0.0
    if sl is not None:
        tau_x[n] = sl.dw  # qd_r1 is state n
        tau_x[isv] = sl.cs
        tau_va = sl.dv
        A[iqd, :] += np.outer(Minv @ b0, tau_x)
        Bm[iqd, 0] += Minv @ b0 * tau_va
        A[isv, isv] = sl.As
        A[isv, n] += sl.bw
        Bm[isv, 0] = sl.bv
    names = ("tip_displacement", "strain", "tip_acceleration")
    Cq, Cqd, Cqdd = _output_rows(model, q0v, names, steady if lin.spin else None)
    # qdd as an output of state and input: rows iqd of A and Bm
    Aqdd, Bqdd = A[iqd, :], Bm[iqd, :]

    def row(i):
        c = np.zeros(N)
        c[iq] = Cq[i]
        c[iqd] += Cqd[i]
        return c + Cqdd[i] @ Aqdd, Cqdd[i] @ Bqdd

    c_tip, d_tip = row(0)
    c_strain, d_strain = row(1)
    c_acc, d_acc = row(2)
    # accelerometer chain driven by the tip acceleration
    A[iac, iac] = Aa
    A[iac, :] += Ba @ c_acc[None, :]
    Bm[iac, :] += Ba @ d_acc[None, :]
    c_accv = np.zeros(N)
    c_accv[iac] = Ca[0]
    c_accv += Da[0, 0] * c_acc
    d_accv = Da[0, 0] * d_acc
    c_q1 = np.zeros(N)
    c_q1[0] = 1.0
    d_tau = np.array([tau_va, 0.0, 0.0, 0.0])
    C = np.vstack([sensors.pot_gain * c_q1, c_accv, sensors.gauge_gain * c_strain, c_strain,
                   c_tip, c_acc, c_q1, tau_x])
    Dm = np.vstack([np.zeros(4), d_accv, sensors.gauge_gain * d_strain, d_strain, d_tip,
                    d_acc, np.zeros(4), d_tau])
    states = (list(model.dofs) + [rate_name(d) for d in model.dofs]
              + list(sl.names if sl else ()) + [f"acc_filter{k + 1}" for k in range(na)])
    del nl
    return control.ss(A, Bm, C, Dm, inputs=list(PLANT_INPUTS), outputs=list(PLANT_OUTPUTS),
                      states=states)


@dataclass(frozen=True)
class ZPK:
    """H(s) = gain * prod(s - zeros) / prod(s - poles), s in rad/s."""

    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    input: str
    output: str
    delay: float = 0.0

    def __call__(self, s):
        s = np.asarray(s, dtype=complex)
        num = np.prod([s - z for z in self.zeros], axis=0) if self.zeros.size else 1.0
        den = np.prod([s - p for p in self.poles], axis=0) if self.poles.size else 1.0
        return self.gain * num / den * np.exp(-s * self.delay)

    def modes(self) -> list[dict[str, float]]:
        """Oscillatory pole pairs: frequency (Hz) and damping ratio."""
        out = []
        for p in sorted((p for p in self.poles if p.imag > 0), key=abs):
            out.append({"f_hz": float(abs(p) / (2 * np.pi)), "zeta": float(-p.real / abs(p))})
        return out

    def to_dict(self) -> dict:
        """Plain data; complex zeros and poles as [re, im] pairs (rad/s)."""
        return {"input": self.input, "output": self.output, "gain": float(self.gain),
                "zeros": [[z.real, z.imag] for z in np.asarray(self.zeros, complex)],
                "poles": [[p.real, p.imag] for p in np.asarray(self.poles, complex)],
                "delay": self.delay, "modes": self.modes()}

    def to_control(self, pade_order: int = 3):
        """python-control ``TransferFunction`` (the delay as a Pade approximation)."""
        import control

        sys = control.zpk(self.zeros, self.poles, self.gain, inputs=[self.input],
                          outputs=[self.output])
        if self.delay > 0:
            num, den = control.pade(self.delay, pade_order)
            sys = sys * control.tf(num, den)
        return sys


def _cancel(zeros: np.ndarray, poles: np.ndarray, tol: float):
    zeros, poles = list(zeros), list(poles)
    keep_p = []
    for p in poles:
        if zeros:
            d = [abs(p - z) for z in zeros]
            k = int(np.argmin(d))
            if d[k] <= tol * max(1.0, abs(p)):
                zeros.pop(k)
                continue
        keep_p.append(p)
    return np.array(zeros, dtype=complex), np.array(keep_p, dtype=complex)


def transfer_function(model: NumericModel, input: str, output: str, q0=None, *,
                      cancel_tol: float = 1e-7, spin: float = 0.0) -> ZPK:
    """Transfer function from ``input`` to ``output`` of :func:`plant` about ``q0`` (about
    the steady state at the slew rate ``spin``, rad/s, if given).

    Uncontrollable and unobservable modes are removed by cancelling coincident poles and
    zeros (relative distance below ``cancel_tol``).  Sensor outputs (``pot``, ``acc``,
    ``gauge``) carry the sensors' transport delay.
    """
    from scipy.linalg import eig, eigvals, matrix_balance

    if input not in PLANT_INPUTS:
        raise InputError(f"unknown input {input!r}; expected one of {', '.join(PLANT_INPUTS)}")
    output = canonical(output)  # "tip" was renamed "tip_displacement"
    if output not in PLANT_OUTPUTS:
        raise InputError(f"unknown output {output!r}; expected one of "
                         f"{', '.join(PLANT_OUTPUTS)}")
    if input == "Va" and model.params.servo is None:
        raise InputError("input 'Va' needs a [servo] section in the rig file")
    if input.startswith("base") and not model.has_base_motion:
        raise InputError(f"input {input!r} needs formulation 'full' (the {model.spec.formulation}"
                         " formulation has no macro-manipulator motion)")
    sys = plant(model, q0, spin=spin)
    i, o = PLANT_INPUTS.index(input), PLANT_OUTPUTS.index(output)
    A, b, c, d = sys.A, sys.B[:, [i]], sys.C[[o], :], sys.D[o, i]
    Ab, T = matrix_balance(A, permute=False, separate=False)
    Ti = np.linalg.inv(T)
    A, b, c = Ab, Ti @ b, c @ T
    poles = eigvals(A)
    n = A.shape[0]
    pencil_a = np.block([[A, b], [c, np.array([[d]])]])
    pencil_b = np.block([[np.eye(n), np.zeros((n, 1))], [np.zeros((1, n + 1))]])
    gz = eig(pencil_a, pencil_b, right=False)
    zeros = gz[np.isfinite(gz) & (np.abs(gz) < 1e12)]
    zeros, poles = _cancel(zeros, poles, cancel_tol)
    # gain from the response at a point away from poles and zeros
    scale = max(1.0, float(np.max(np.abs(poles), initial=1.0)))
    s0 = 0.37 * scale * (1 + 1j)
    h0 = (c @ np.linalg.solve(s0 * np.eye(n) - A, b))[0, 0] + d
    k = h0 * np.prod(s0 - poles) / np.prod(s0 - zeros) if zeros.size else h0 * np.prod(s0 - poles)
    delay = model.params.sensors.delay if output in ("pot", "acc", "gauge") else 0.0
    if abs(k) == 0 or not np.isfinite(k):
        return ZPK(np.array([], complex), poles, 0.0, input, output, delay)
    return ZPK(zeros, poles, float(k.real), input, output, delay)
