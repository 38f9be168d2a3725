"""Symbolic transfer functions of the servo-driven 1-link, 1-mode FSMS (paper eqs. 11-14).

Linearized about (q0, qd = 0), the mechanism is

    (M_rr s^2 + c_r s) Q_r + M_rf s^2 Q_f = T
    M_rf s^2 Q_r + (M_ff s^2 + c_f s + K_ff) Q_f = b T

with T the joint torque (b = psi'(L_f) in the paper formulation, 0 with exact kinematics,
where the reaction acts through M_rf).  The servo closes on the joint rate:

    T = k_t I,   (L_a s + R_a) I = E - K_e eta s Q_r,   E = K_v (1 + K_i / s)(V_a - K_tach s Q_r)

with k_t = eta * efficiency * K_t.  For L_a = 0 and K_i = 0 the result has the structure of the
paper's eqs. 13-14 (re-derived; the printed eq. 11 is garbled):

    s Q_r / V_a = G_v (b2 s^2 + b1 s + b0) / Den(s)
    Q_f / V_a   = G_v (f1 s + f0) / Den(s)
    Den(s) = s (a2 s^2 + a1 s + a0) + c_r (M_ff s^2 + c_f s + K_ff) + G_w (b2 s^2 + b1 s + b0)

    a2 = M_rr M_ff - M_rf^2,  a1 = M_rr c_f,  a0 = M_rr K_ff
    b2 = M_ff - b M_rf,       b1 = c_f,       b0 = K_ff
    f1 = b M_rr - M_rf,       f0 = b c_r
    G_v = k_t K_v / R_a  (the paper's K_v),   G_w = k_t (K_v K_tach + K_e eta) / R_a  (K_v K_b)

The paper's printed a2 = M_ff M_rr - M_ff M_rf is a misprint of M_rr M_ff - M_rf^2 (the
determinant of the mass matrix), and its b1 = N_rf is the modal damping (N_rf vanishes on
linearization).  Sensor outputs multiply Q_f by K_form (strain), psi(L_f) (tip), the gauge and
accelerometer gains, and the accelerometer chain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..errors import InputError
from ..rig.servo import joint_additions
from .linearization import linearize
from .statespace import output_rows

__all__ = ["ServoTransfer", "numeric_symbols", "servo_transfer"]

s = sp.Symbol("s")
_NAMES = ("M_rr", "M_rf", "M_ff", "K_ff", "c_r", "c_f", "b", "k_t", "K_v", "K_tach", "K_i",
          "K_e", "eta", "R_a", "L_a", "K_form", "psi_tip")
SYM = {n: sp.Symbol(n) for n in _NAMES}


@dataclass(frozen=True)
class ServoTransfer:
    """Symbolic transfer functions from V_a (rational in ``s``) and the eq. 13-14 coefficients."""

    joint_rate: sp.Expr   # s Q_r / V_a
    modal: sp.Expr        # Q_f / V_a
    coefficients: dict    # a2, a1, a0, b2, b1, b0, f1, f0, G_v, G_w (L_a = K_i = 0 form)

    def latex(self) -> str:
        c = self.coefficients
        lines = [
            r"\frac{s Q_r}{V_a} = \frac{G_v (b_2 s^2 + b_1 s + b_0)}{\mathrm{Den}(s)}, \quad "
            r"\frac{Q_f}{V_a} = \frac{G_v (f_1 s + f_0)}{\mathrm{Den}(s)}",
            r"\mathrm{Den}(s) = s(a_2 s^2 + a_1 s + a_0) + c_r (M_{ff} s^2 + c_f s + K_{ff})"
            r" + G_w (b_2 s^2 + b_1 s + b_0)",
        ]
        for k, v in c.items():
            lines.append(f"{sp.latex(sp.Symbol(k))} = {sp.latex(v)}")
        return "\n\n".join(lines)


def servo_transfer() -> ServoTransfer:
    """Solve the linear servo + mechanism equations symbolically."""
    S = SYM
    amp = S["K_v"] * (1 + S["K_i"] / s)  # velocity-loop amplifier (PI when K_i > 0)
    # unknowns (Q_r, Q_f, I) per unit V_a; Cramer's rule keeps this fast (no sp.solve)
    A = sp.Matrix([
        [S["M_rr"] * s**2 + S["c_r"] * s, S["M_rf"] * s**2, -S["k_t"]],
        [S["M_rf"] * s**2, S["M_ff"] * s**2 + S["c_f"] * s + S["K_ff"], -S["b"] * S["k_t"]],
        [amp * S["K_tach"] * s + S["K_e"] * S["eta"] * s, 0, S["L_a"] * s + S["R_a"]],
    ])
    rhs = sp.Matrix([0, 0, amp])
    det = A.det(method="berkowitz")

    def cramer(col):
        Ai = A.copy()
        Ai[:, col] = rhs
        return Ai.det(method="berkowitz") / det

    # cancel only: sp.factor of these multivariate rationals (Wang's algorithm) took 1.4 s
    # in most processes and over 30 s, once 20 min, in about one in ten (the run-to-run
    # order of sympy's internals); the coefficients below carry the readable structure
    joint_rate = sp.cancel(s * cramer(0))
    modal = sp.cancel(cramer(1))
    M_rr, M_rf, M_ff, K_ff, c_f, c_r, b = (S[k] for k in ("M_rr", "M_rf", "M_ff", "K_ff", "c_f",
                                                          "c_r", "b"))
    coeffs = {
        "a2": M_rr * M_ff - M_rf**2, "a1": M_rr * c_f, "a0": M_rr * K_ff,
        "b2": M_ff - b * M_rf, "b1": c_f, "b0": K_ff,
        "f1": b * M_rr - M_rf, "f0": b * c_r,
        "G_v": S["k_t"] * S["K_v"] / S["R_a"],
        "G_w": S["k_t"] * (S["K_v"] * S["K_tach"] + S["K_e"] * S["eta"]) / S["R_a"],
    }
    return ServoTransfer(joint_rate, modal, coeffs)


def numeric_symbols(model, q0: float = 0.0) -> dict[str, float]:
    """Values of the symbols above for a 1-link, 1-mode rig with a velocity servo."""
    params = model.params
    servo = params.servo
    if model.n_links != 1 or model.n_modes != 1:
        raise InputError("the symbolic servo transfer functions are for 1 link and 1 mode")
    if servo is None or servo.mode != "velocity":
        raise InputError("the symbolic servo transfer functions need a velocity [servo]")
    lin = linearize(model, [q0], "free")
    j_add, b_add = joint_additions(servo)
    Cq, _, _ = output_rows(model, np.asarray(lin.q0), ("strain", "tip_displacement"))
    return {
        "M_rr": lin.M[0, 0] + j_add, "M_rf": lin.M[0, 1], "M_ff": lin.M[1, 1],
        "K_ff": lin.K[1, 1], "c_r": lin.D[0, 0] + b_add, "c_f": lin.D[1, 1], "b": lin.B[1, 0],
        "k_t": servo.gear_ratio * servo.efficiency * servo.torque_constant,
        "K_v": servo.velocity_gain, "K_tach": servo.tach_gain, "K_i": servo.integral_gain,
        "K_e": servo.back_emf, "eta": servo.gear_ratio, "R_a": servo.resistance,
        "L_a": servo.inductance, "K_form": Cq[0, 1], "psi_tip": Cq[1, 1],
    }
