"""Sensor models: potentiometer, accelerometer chain, strain-gauge bridge, ADC.

- Potentiometer on joint 1: ``pot = pot_gain * q_r1 + pot_offset`` (V).
- Accelerometer at the beam tip, transverse: a charge amplifier with a first-order high-pass
  at f_c.  In ``displacement`` mode (the paper's integrating preamplifier) the chain is
  ``acc_gain / (s + w_c)^2`` applied to the tip acceleration, i.e. ``acc_gain * w_tip`` above
  f_c; in ``acceleration`` mode it is ``acc_gain * s / (s + w_c)`` applied to it.
- Strain gauge bridge: ``gauge = gauge_gain * strain`` with the strain at ``gauge_position``
  (eq. 12 generalised: strain = e_b/2 * sum psi_i''(x_g) q_fi).
- ADC: clipping at +-adc_range, quantization to adc_bits, white noise per channel, and a
  transport delay common to all channels.
"""

from __future__ import annotations

import math

import numpy as np

from .params import Sensors

__all__ = ["SENSOR_NAMES", "acc_filter", "adc", "sensor_signals"]

SENSOR_NAMES = ("pot", "acc", "gauge")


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


def adc(x: np.ndarray, sensors: Sensors) -> np.ndarray:
    """Clip to the ADC range and quantize to its resolution."""
    x = np.asarray(x, dtype=float)
    rng = sensors.adc_range
    if rng > 0:
        x = np.clip(x, -rng, rng)
        if sensors.adc_bits > 0:
            lsb = 2 * rng / 2**sensors.adc_bits
            x = np.round(x / lsb) * lsb
    return x


def sensor_signals(t: np.ndarray, q_r1: np.ndarray, strain: np.ndarray,
                   tip_acceleration: np.ndarray, sensors: Sensors,
                   rng: np.random.Generator | None = None, *, quantize: bool = True
                   ) -> dict[str, np.ndarray]:
    """Sensor voltages (V) from simulated signals sampled at the times ``t``."""
    from scipy.signal import lsim

    t = np.asarray(t, dtype=float)
    A, B, C, D = acc_filter(sensors)
    if t.size > 1:
        _, acc, _ = lsim((A, B, C, D), np.asarray(tip_acceleration, float), t)
    else:
        acc = D[0, 0] * np.asarray(tip_acceleration, float)
    out = {
        "pot": sensors.pot_gain * np.asarray(q_r1, float) + sensors.pot_offset,
        "acc": np.atleast_1d(acc),
        "gauge": sensors.gauge_gain * np.asarray(strain, float),
    }
    if sensors.delay > 0 and t.size > 1:
        for key, sig in out.items():
            out[key] = np.interp(t - sensors.delay, t, sig, left=sig[0])
    if rng is not None:
        for key, sd in (("pot", sensors.noise_pot), ("acc", sensors.noise_acc),
                        ("gauge", sensors.noise_gauge)):
            if sd > 0:
                out[key] = out[key] + rng.normal(0.0, sd, size=out[key].shape)
    if quantize:
        out = {k: adc(v, sensors) for k, v in out.items()}
    return out
