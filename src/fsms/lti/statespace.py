"""The linear plant of a rig: servo + mechanism + sensors as one python-control
``StateSpace`` about a rest configuration (or a steady spin), inputs and outputs named."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.compile import NumericModel
from ..names import rate_name
from ..names import unit as signal_unit
from ..rig.sensors import acc_filter
from ..rig.servo import joint_additions, servo_linear
from .linearization import linearize, spin_base

__all__ = ["PLANT_INPUTS", "PLANT_OUTPUTS", "PlantArrays", "output_rows", "plant",
           "plant_arrays"]

PLANT_INPUTS = ("Va", "torque", "base_radial", "base_slew")
PLANT_OUTPUTS = ("pot", "acc", "gauge", "strain", "tip_displacement", "tip_acceleration", "q_r1",
                 "torque")  # names and units: fsms.names
_INPUT_UNITS = {name: signal_unit(name) for name in PLANT_INPUTS}
_OUTPUT_UNITS = {name: signal_unit(name) for name in PLANT_OUTPUTS}


def output_rows(model: NumericModel, q0: np.ndarray, names: tuple[str, ...], base=None):
    """Linear maps of model outputs about (q0, qd = qdd = 0, ``base``: the steady base
    state, default at rest): y ~ Cq dq + Cqd dqd + Cqdd dqdd, from the symbolic output
    Jacobians."""
    J = model.output_jacobians(q0, base=base)
    return tuple(np.array([J[name][k] for name in names]) for k in range(3))


@dataclass(frozen=True)
class PlantArrays:
    """The matrices of :func:`plant` without python-control (whose import costs more than a
    short closed-loop run): x' = A x + B u, y = C x + D u, with the names of u, y and x."""
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    states: tuple[str, ...]


def plant(model: NumericModel, q0=None, *, spin: float = 0.0):
    """Linear model of servo + mechanism + sensors about ``(q0, qd = 0)``, base at rest
    (or, with ``spin`` in rad/s, about the steady state at that slew rate, joints held at
    q0: see :func:`linearize`).

    Returns a python-control ``StateSpace`` with inputs ``Va`` (servo reference, V; only if
    the rig has a ``[servo]``), ``torque`` (external torque on joint 1, N m), ``base_radial``
    (macro radial acceleration, m/s^2) and ``base_slew`` (slew acceleration, rad/s^2), and
    outputs ``pot``, ``acc``, ``gauge`` (sensor voltages, V), ``strain``, ``tip_displacement`` (m),
    ``tip_acceleration`` (m/s^2), ``q_r1`` (rad) and ``torque`` (servo torque on joint 1).
    Sensor transport delay is not included (see :func:`fsms.lti.transfer.transfer_function`).
    The same matrices without python-control: :func:`plant_arrays`.
    """
    import control  # heavy (python-control): imported when a StateSpace is first built

    a = plant_arrays(model, q0, spin=spin)
    return control.ss(a.A, a.B, a.C, a.D, inputs=list(a.inputs), outputs=list(a.outputs),
                      states=list(a.states))


def plant_arrays(model: NumericModel, q0=None, *, spin: float = 0.0) -> PlantArrays:
    """The matrices and signal names of :func:`plant` as NumPy arrays."""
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
        steady = spin_base(model, lin.spin)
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
    Cq, Cqd, Cqdd = output_rows(model, q0v, names, steady if lin.spin else None)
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
    return PlantArrays(A, Bm, C, Dm, PLANT_INPUTS, PLANT_OUTPUTS, tuple(states))
