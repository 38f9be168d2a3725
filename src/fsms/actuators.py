"""DC motor, gearbox and amplifier (velocity servo or current mode) on the first micro joint.

The servo is described by :class:`fsms.params.Servo`.  Its states are the armature current
``i`` (only when the inductance L_a > 0) and the integral of the velocity error ``z`` (only
when K_i > 0).  In velocity mode

    e   = sat( K_v (V_a - K_tach qd_r) + K_v K_i z )           amplifier voltage
    z'  = V_a - K_tach qd_r
    L_a i' = e - R_a i - K_e eta qd_r     (L_a = 0: i = (e - K_e eta qd_r) / R_a)
    tau = eta * efficiency * K_t * i                              torque on the joint

and in current mode ``i = K_a V_a``.  The rotor's inertia J_m and friction b_m act on the
joint as eta^2 J_m and eta^2 b_m (added to the mechanism by :func:`joint_additions`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Servo

__all__ = ["ServoLinear", "joint_additions", "servo_derivatives", "servo_linear",
           "servo_state_names"]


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


def servo_derivatives(servo: Servo, xs: np.ndarray, va: float, qd_r: float
                      ) -> tuple[float, np.ndarray, float]:
    """Nonlinear servo (with amplifier saturation): (joint torque, d xs/dt, voltage e)."""
    kt = _torque_per_amp(servo)
    if servo.mode == "current":
        return kt * servo.current_gain * va, np.zeros(0), 0.0
    names = servo_state_names(servo)
    dxs = np.zeros(len(names))
    err = va - servo.tach_gain * qd_r
    e = servo.velocity_gain * err
    k = 0
    i_state = None
    if servo.inductance > 0:
        i_state = xs[k]
        k += 1
    if servo.integral_gain > 0:
        e += servo.velocity_gain * servo.integral_gain * xs[k]
        # anti-windup: stop integrating while the amplifier saturates and the error would
        # drive it further into saturation
        saturated = abs(e) >= servo.voltage_limit and np.sign(err) == np.sign(e)
        dxs[k] = 0.0 if saturated else err
    e = float(np.clip(e, -servo.voltage_limit, servo.voltage_limit))
    back = servo.back_emf * servo.gear_ratio * qd_r
    if i_state is None:
        current = (e - back) / servo.resistance
    else:
        current = i_state
        dxs[0] = (e - servo.resistance * i_state - back) / servo.inductance
    return kt * current, dxs, e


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
