"""DC motor, gearbox and amplifier (velocity servo or current mode) on the first micro joint.

The servo is described by :class:`fsms.params.Servo`.  Its states are the armature current
``i`` (only when the inductance L_a > 0) and the integral of the velocity error ``z`` (only
when K_i > 0).  In velocity mode

    e   = sat( K_v (V_a - K_tach qd_r) + K_v K_i z )           amplifier voltage
    z'  = V_a - K_tach qd_r        (held while e saturates in the direction of the error)
    L_a i' = e - R_a i - K_e eta qd_r     (L_a = 0: i = (e - K_e eta qd_r) / R_a)
    tau = eta * efficiency * K_t * i                              torque on the joint

and in current mode ``i = K_a V_a``.  The rotor's inertia J_m and friction b_m act on the
joint as eta^2 J_m and eta^2 b_m (:func:`joint_additions`).

The law is written once, in :func:`servo_law`: a plain function of floats and flat arrays
that Python calls as it is and the compiled plant kernels (:mod:`fsms.simulate.plant`)
compile with numba.  Its parameters travel as the vector of :func:`servo_vector`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..params import Servo

__all__ = ["SV_SIZE", "ServoLinear", "joint_additions", "servo_derivatives", "servo_law",
           "servo_linear", "servo_state_names", "servo_vector"]

# layout of the servo vector (offsets from its start)
SV_MODE = 0      # 0 velocity, 1 current
SV_KT = 1        # eta * efficiency * K_t, torque per ampere at the joint
SV_KV = 2        # K_v
SV_KTACH = 3     # K_tach
SV_KI = 4        # K_i
SV_VLIM = 5      # amplifier voltage limit
SV_R = 6         # R_a
SV_L = 7         # L_a
SV_KE = 8        # K_e * eta, back-emf per joint rate
SV_KA = 9        # K_a (current mode)
SV_ICUR = 10     # index of the current among the servo states (-1: none)
SV_IINT = 11     # index of the error integral among the servo states (-1: none)
SV_JADD = 12     # eta^2 J_m, inertia added at the joint
SV_BADD = 13     # eta^2 b_m, viscous friction added at the joint
SV_SIZE = 14


def servo_state_names(servo: Servo) -> tuple[str, ...]:
    """Names of the servo's own states, in order."""
    if servo.mode == "current":
        return ()
    names = []
    if servo.inductance > 0:
        names.append("servo_current")
    if servo.integral_gain > 0:
        names.append("servo_integral")
    return tuple(names)


def joint_additions(servo: Servo | None) -> tuple[float, float]:
    """(inertia, viscous friction) that the motor adds at the joint: eta^2 J_m, eta^2 b_m."""
    if servo is None:
        return 0.0, 0.0
    return servo.reflected_inertia, servo.reflected_friction


def _torque_per_amp(servo: Servo) -> float:
    return servo.gear_ratio * servo.efficiency * servo.torque_constant


def servo_vector(servo: Servo) -> np.ndarray:
    """The parameters :func:`servo_law` reads, as one float vector (layout ``SV_*``)."""
    names = servo_state_names(servo)
    sv = np.zeros(SV_SIZE)
    sv[SV_MODE] = 1.0 if servo.mode == "current" else 0.0
    sv[SV_KT] = _torque_per_amp(servo)
    sv[SV_KV], sv[SV_KTACH], sv[SV_KI] = (servo.velocity_gain, servo.tach_gain,
                                          servo.integral_gain)
    sv[SV_VLIM] = servo.voltage_limit
    sv[SV_R], sv[SV_L] = servo.resistance, servo.inductance
    sv[SV_KE] = servo.back_emf * servo.gear_ratio
    sv[SV_KA] = servo.current_gain
    sv[SV_ICUR] = names.index("servo_current") if "servo_current" in names else -1
    sv[SV_IINT] = names.index("servo_integral") if "servo_integral" in names else -1
    sv[SV_JADD], sv[SV_BADD] = joint_additions(servo)
    return sv


def servo_law(sv, s0, x, i0, va, qd, dx, j0):
    """The nonlinear servo (amplifier saturation, anti-windup): returns (joint torque N m,
    amplifier voltage e V) and writes the servo-state derivatives into ``dx[j0:]``.

    ``sv[s0:]`` is :func:`servo_vector`, ``x[i0:]`` the servo states, ``va`` the reference
    (V), ``qd`` the joint rate (rad/s).  Plain floats and flat arrays, no allocation: the
    compiled plant kernels use this very function.
    """
    if sv[s0 + SV_MODE] == 1.0:
        return sv[s0 + SV_KT] * sv[s0 + SV_KA] * va, 0.0
    ii = int(sv[s0 + SV_ICUR])
    iz = int(sv[s0 + SV_IINT])
    kv = sv[s0 + SV_KV]
    vlim = sv[s0 + SV_VLIM]
    err = va - sv[s0 + SV_KTACH] * qd
    e = kv * err
    if iz >= 0:
        e += kv * sv[s0 + SV_KI] * x[i0 + iz]
        # anti-windup: stop integrating while the amplifier saturates and the error would
        # drive it further into saturation
        saturated = abs(e) >= vlim and ((err > 0.0) == (e > 0.0)) and err != 0.0
        dx[j0 + iz] = 0.0 if saturated else err
    if e > vlim:
        e = vlim
    elif e < -vlim:
        e = -vlim
    back = sv[s0 + SV_KE] * qd
    if ii >= 0:
        current = x[i0 + ii]
        dx[j0 + ii] = (e - sv[s0 + SV_R] * current - back) / sv[s0 + SV_L]
    else:
        current = (e - back) / sv[s0 + SV_R]
    return sv[s0 + SV_KT] * current, e


def servo_derivatives(servo: Servo, xs: np.ndarray, va: float, qd_r: float
                      ) -> tuple[float, np.ndarray, float]:
    """Nonlinear servo (with amplifier saturation): (joint torque, d xs/dt, voltage e)."""
    xs = np.ascontiguousarray(xs, dtype=float)
    dxs = np.zeros(len(servo_state_names(servo)))
    tau, e = servo_law(servo_vector(servo), 0, xs, 0, float(va), float(qd_r), dxs, 0)
    return float(tau), dxs, float(e)


@dataclass(frozen=True)
class ServoLinear:
    """Linear servo (no saturation) as seen by the joint:

    ``xs' = As xs + bv V_a + bw qd_r``,  ``tau = cs xs + dv V_a + dw qd_r``.
    """

    As: np.ndarray
    bv: np.ndarray
    bw: np.ndarray
    cs: np.ndarray
    dv: float
    dw: float
    names: tuple[str, ...]


def servo_linear(servo: Servo) -> ServoLinear:
    """The servo linearized (saturation ignored)."""
    kt = _torque_per_amp(servo)
    names = servo_state_names(servo)
    n = len(names)
    As, bv, bw, cs = np.zeros((n, n)), np.zeros(n), np.zeros(n), np.zeros(n)
    if servo.mode == "current":
        return ServoLinear(As, bv, bw, cs, kt * servo.current_gain, 0.0, names)
    Kv, Kt_, Ki = servo.velocity_gain, servo.tach_gain, servo.integral_gain
    back = servo.back_emf * servo.gear_ratio
    # amplifier voltage e = Kv Va - Kv Kt qd + Kv Ki z  (linear in Va, qd, z)
    e_v, e_w = Kv, -Kv * Kt_
    e_z = np.zeros(n)
    iz = names.index("servo_integral") if "servo_integral" in names else None
    if iz is not None:
        e_z[iz] = Kv * Ki
        bv[iz], bw[iz] = 1.0, -Kt_
    if "servo_current" in names:
        ii = names.index("servo_current")
        L, R = servo.inductance, servo.resistance
        As[ii, :] += e_z / L
        As[ii, ii] -= R / L
        bv[ii] += e_v / L
        bw[ii] += (e_w - back) / L
        cs[ii] = kt
        return ServoLinear(As, bv, bw, cs, 0.0, 0.0, names)
    R = servo.resistance
    cs = kt * e_z / R
    return ServoLinear(As, bv, bw, cs, kt * e_v / R, kt * (e_w - back) / R, names)
