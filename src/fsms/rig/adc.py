"""The converters between the rig and the computer: ADC (sensor voltages in) and DAC
(servo reference out).

Both clip to their range ``+-full_scale`` and round to their resolution, one LSB =
``2 full_scale / 2**bits``.  :func:`quantize` is the one equation: written with numpy's
element-wise functions it takes a float (the compiled plant kernels compile it with numba,
the virtual DAQ calls it per read) or an array (records).
"""

from __future__ import annotations

import numpy as np

from ..params import Sensors

__all__ = ["adc", "lsb", "quantize"]


def lsb(full_scale: float, bits: int) -> float:
    """One step of a converter of range ``+-full_scale`` and ``bits`` bits (0: no
    quantization, or no clipping either when ``full_scale`` is 0)."""
    return 2.0 * full_scale / 2**int(bits) if full_scale > 0 and bits > 0 else 0.0


def quantize(x, full_scale, step):
    """Clip ``x`` to ``+-full_scale`` (when > 0) and round it to a multiple of ``step``
    (when > 0; halves to even, as ``np.round``).  A float or an array."""
    if full_scale > 0:
        x = np.minimum(np.maximum(x, -full_scale), full_scale)
        if step > 0:
            x = np.rint(x / step) * step
    return x


def adc(x, sensors: Sensors) -> np.ndarray:
    """Sensor voltages as the rig's ADC reads them (``[sensors] adc_range, adc_bits``)."""
    rng = sensors.adc_range
    return np.asarray(quantize(np.asarray(x, dtype=float), rng, lsb(rng, sensors.adc_bits)),
                      dtype=float)
