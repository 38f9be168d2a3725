"""Transfer functions of the linear plant as zeros, poles and gain (:class:`ZPK`), with
uncontrollable / unobservable modes cancelled and the sensors' transport delay."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, eigvals, matrix_balance

from ..errors import InputError
from ..model.compile import NumericModel
from ..names import canonical
from .statespace import PLANT_INPUTS, PLANT_OUTPUTS, plant

__all__ = ["ZPK", "transfer_function"]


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
