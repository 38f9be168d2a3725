"""The sensor chain: potentiometer, accelerometer with its charge amplifier, strain gauge.

- Potentiometer on joint 1: ``pot = pot_gain * q_r1 + pot_offset`` (V).
- Accelerometer at the beam tip, transverse: a charge amplifier with a first-order high-pass
  at f_c.  In ``displacement`` mode (the paper's integrating preamplifier) the chain is
  ``acc_gain / (s + w_c)^2`` applied to the tip acceleration, i.e. ``acc_gain * w_tip`` above
  f_c; in ``acceleration`` mode it is ``acc_gain * s / (s + w_c)`` applied to it.
- Strain gauge bridge: ``gauge = gauge_gain * strain`` with the strain at ``gauge_position``
  (eq. 12 generalised: strain = e_b/2 * sum psi_i''(x_g) q_fi).

The ADC that reads them is :mod:`fsms.rig.adc`.  Each conversion is written once, as a
plain function of floats (and flat arrays for the accelerometer chain's states) that
Python calls as it is and the compiled plant kernels compile with numba; the chain's
parameters travel as the vector of :func:`sensor_vector`.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import Sensors

__all__ = ["SENSOR_NAMES", "SEN_SIZE", "acc_chain_derivative", "acc_filter", "acc_voltage",
           "gauge_strain", "gauge_voltage", "pot_angle", "pot_voltage", "sensor_vector"]

#: the sensor voltages' signal names (registered in :mod:`fsms.names`, unit V)
SENSOR_NAMES = ("pot", "acc", "gauge")

# layout of the sensor vector (offsets from its start); the accelerometer chain has one or
# two states, its A, B, C stored for two
SEN_POT_GAIN = 0
SEN_POT_OFFSET = 1
SEN_GAUGE_GAIN = 2
SEN_NA = 3       # number of accelerometer-chain states
SEN_ACC_D = 4    # direct term D
SEN_ACC_A = 5    # A, 2 x 2 row-major
SEN_ACC_B = 9    # B, 2
SEN_ACC_C = 11   # C, 2
SEN_SIZE = 13


def acc_filter(sensors: Sensors) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space (A, B, C, D) of the accelerometer chain, input tip acceleration (m/s^2)."""
    wc = 2 * math.pi * sensors.acc_highpass_hz
    k = sensors.acc_gain
    if sensors.acc_output == "displacement":
        A = np.array([[-wc, 0.0], [1.0, -wc]])
        B = np.array([[1.0], [0.0]])
        C = np.array([[0.0, k]])
        D = np.zeros((1, 1))
    else:
        A = np.array([[-wc]])
        B = np.array([[1.0]])
        C = np.array([[-k * wc]])
        D = np.array([[k]])
    return A, B, C, D


def sensor_vector(sensors: Sensors) -> np.ndarray:
    """The parameters the functions below read, as one float vector (layout ``SEN_*``)."""
    A, B, C, D = acc_filter(sensors)
    na = A.shape[0]
    sen = np.zeros(SEN_SIZE)
    sen[SEN_POT_GAIN], sen[SEN_POT_OFFSET] = sensors.pot_gain, sensors.pot_offset
    sen[SEN_GAUGE_GAIN] = sensors.gauge_gain
    sen[SEN_NA] = na
    sen[SEN_ACC_D] = D[0, 0]
    for i in range(na):
        for j in range(na):
            sen[SEN_ACC_A + 2 * i + j] = A[i, j]
        sen[SEN_ACC_B + i] = B[i, 0]
        sen[SEN_ACC_C + i] = C[0, i]
    return sen


def pot_voltage(q, gain, offset):
    """Potentiometer voltage (V) at joint angle ``q`` (rad)."""
    return gain * q + offset


def pot_angle(v, gain, offset):
    """Joint angle (rad) read from a potentiometer voltage ``v`` (NaN with no gain)."""
    return (v - offset) / gain if gain != 0 else math.nan


def gauge_voltage(strain, gain):
    """Strain-gauge bridge voltage (V) at ``strain``."""
    return gain * strain


def gauge_strain(v, gain):
    """Strain read from a bridge voltage ``v`` (NaN with no gain)."""
    return v / gain if gain != 0 else math.nan


def acc_chain_derivative(sen, s0, x, ia, acc, dx, ja):
    """d/dt of the accelerometer chain's states ``x[ia:]`` into ``dx[ja:]``, driven by the
    tip acceleration ``acc`` (m/s^2)."""
    na = int(sen[s0 + SEN_NA])
    for i in range(na):
        s = sen[s0 + SEN_ACC_B + i] * acc
        for j in range(na):
            s += sen[s0 + SEN_ACC_A + 2 * i + j] * x[ia + j]
        dx[ja + i] = s


def acc_voltage(sen, s0, x, ia, acc):
    """Accelerometer-chain output voltage (V) at its states ``x[ia:]`` and tip
    acceleration ``acc``."""
    v = sen[s0 + SEN_ACC_D] * acc
    for j in range(int(sen[s0 + SEN_NA])):
        v += sen[s0 + SEN_ACC_C + j] * x[ia + j]
    return v
