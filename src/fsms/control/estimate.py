"""State estimation from the sensors: a steady-state Kalman filter on the linear plant.

The controllers need the modal coordinates q_f and their rates, which no sensor measures
directly: the strain gauge sees a weighted sum of the modes, the accelerometer another, the
potentiometer the joint angle.  :class:`KalmanObserver` runs the discretized linear model of
servo + mechanism + sensors (:func:`fsms.linear.plant`, zero-order hold on the command) with a
steady-state gain from the discrete Riccati equation, so it also works for N > 1 modes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.linalg import solve_discrete_are

from ..errors import InputError
from ..lti import zoh as discretize  # the name fsms.control.design imports
from ..lti.linearization import linearize
from ..lti.statespace import PLANT_INPUTS, PLANT_OUTPUTS, plant_arrays
from ..model.compile import NumericModel

__all__ = ["ESTIMATORS", "KalmanObserver", "discretize"]

#: the state sources a law can use: the true state of a simulation, or the Kalman filter
ESTIMATORS = ("ideal", "kalman")


def _check_detectable(Ad: np.ndarray, C: np.ndarray, model: NumericModel,
                      measurements: Sequence[str]) -> None:
    """Say which non-decaying mode of the plant a sensor set cannot see (if one).

    The steady-state Riccati equation has a stabilizing solution only if every mode with
    |z| >= 1 is observable (PBH test: rank [z I - Ad; C] = n).  A joint the sensors do not
    measure (joint 2 of a 2-link arm: the potentiometer reads joint 1 only) is a free
    double integrator at z = 1 that no filter can estimate; scipy then fails with "Failed
    to find a finite solution", which names neither the cause nor the cure."""
    n = Ad.shape[0]
    scale = max(1.0, float(np.linalg.norm(C, 2)))
    blind = []
    for zi in np.linalg.eigvals(Ad):
        if abs(zi) < 1.0 - 1e-9 or any(abs(zi - b[0]) < 1e-6 for b in blind):
            continue
        _, sv, Vh = np.linalg.svd(np.vstack([zi * np.eye(n) - Ad, C.astype(complex)]))
        if sv[-1] <= 1e-9 * scale:  # a direction neither the dynamics nor the sensors fix
            blind.append((zi, Vh[-1].conj()))
    if not blind:
        return
    v = np.abs(blind[0][1][: model.n])
    dof = model.dofs[int(np.argmax(v))] if v.max() > 0 else "a rate"
    raise InputError(f"estimator 'kalman' cannot observe rig '{model.params.name}' from "
                     f"{', '.join(measurements)}: a non-decaying mode (mainly {dof}) is "
                     "invisible to these sensors; use the ideal estimator")


class KalmanObserver:
    """Steady-state Kalman filter for the plant's state from sensor voltages.

    Parameters
    ----------
    model : NumericModel of the *design* rig (it may differ from the plant you run)
    dt : sample period, s
    measurements : sensor outputs used, a subset of ('pot', 'acc', 'gauge')
    command : the input the controller drives ('Va' or 'torque')
    q0 : joint angle(s) of the linearization, rad
    meas_noise : standard deviation of each measurement (V); default from the rig's
        sensor noise, floored at 1 mV
    process_noise : standard deviation of an input-equivalent disturbance (same units as
        the command) and of a modal force disturbance (N)
    """

    def __init__(self, model: NumericModel, dt: float,
                 measurements: Sequence[str] = ("gauge", "pot"), command: str = "Va",
                 q0=None, meas_noise: Mapping[str, float] | None = None,
                 process_noise: tuple[float, float] = (0.05, 0.05)):
        bad = [m for m in measurements if m not in ("pot", "acc", "gauge")]
        if bad or not measurements:
            raise InputError(f"observer measurements must be some of pot, acc, gauge (got "
                             f"{list(measurements)})")
        sys = plant_arrays(model, q0)
        self.model = model
        self.dt = float(dt)
        self.measurements = tuple(measurements)
        self.command = command
        self.n = model.n
        iu = PLANT_INPUTS.index(command)
        rows = [PLANT_OUTPUTS.index(m) for m in measurements]
        A, B = np.asarray(sys.A), np.asarray(sys.B)
        self.C = np.asarray(sys.C)[rows, :]
        self.Du = np.asarray(sys.D)[rows, iu]
        self.Ad, Bd = discretize(A, B, self.dt)
        self.Bd = Bd[:, iu]
        # process noise: on the command channel and a force on every modal coordinate

        n, nl = self.n, model.n_links
        Minv = np.linalg.inv(np.asarray(linearize(model, q0, "free").M))
        G = np.zeros((A.shape[0], 1 + model.n_modes))
        G[:, 0] = B[:, iu]
        G[n:2 * n, 1:] = Minv[:, nl:]
        _, Gd = discretize(A, G, self.dt)
        sd_u, sd_f = process_noise
        Q = Gd @ np.diag([sd_u**2] + [sd_f**2] * model.n_modes) @ Gd.T
        Q += 1e-18 * np.eye(Q.shape[0])
        sensors = model.params.sensors
        default = {"pot": sensors.noise_pot, "acc": sensors.noise_acc,
                   "gauge": sensors.noise_gauge}
        sd = [max((meas_noise or {}).get(m, default[m]), 1e-3) for m in measurements]
        R = np.diag(np.square(sd))
        try:
            P = solve_discrete_are(self.Ad.T, self.C.T, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            _check_detectable(self.Ad, self.C, model, measurements)  # names the cause
            raise InputError(f"estimator 'kalman': no steady-state filter for rig "
                             f"'{model.params.name}' from {', '.join(measurements)} ({exc}); "
                             "use the ideal estimator") from None
        self.L = P @ self.C.T @ np.linalg.inv(self.C @ P @ self.C.T + R)  # filter gain
        self.x = np.zeros(A.shape[0])
        self.x_filtered = self.x.copy()
        self._u = 0.0

    def reset(self) -> None:
        self.x[:] = 0.0
        self._u = 0.0

    def correct(self, y: Mapping[str, float]) -> np.ndarray:
        """Measurement update with the sensor voltages ``y``; returns the filtered state."""
        z = np.array([y[m] for m in self.measurements], dtype=float)
        innov = z - self.C @ self.x - self.Du * self._u
        self.x_filtered = self.x + self.L @ innov
        return self.x_filtered

    def predict(self, u: float) -> None:
        """Time update: the command ``u`` is held over the coming sample period."""
        self.x = self.Ad @ self.x_filtered + self.Bd * u
        self._u = u

    def update(self, y: Mapping[str, float], u: float) -> np.ndarray:
        """Correct with ``y``, then predict with ``u`` (when the command is known already)."""
        xf = self.correct(y)
        self.predict(u)
        return xf

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) parts of a state estimate."""
        return x[: self.n], x[self.n: 2 * self.n]
