"""The rig's hardware equations, each written once: the velocity servo
(:mod:`fsms.rig.servo`), the sensor chain (:mod:`fsms.rig.sensors`) and the converters
(:mod:`fsms.rig.adc`; its array form for records is
:func:`fsms.rig.adc.adc`).

They are plain functions of floats and flat arrays: Python calls them as they are, and the
compiled plant kernels (:mod:`fsms.simulate.plant`) compile the same functions with numba.
"""

from .adc import lsb, quantize
from .sensors import SENSOR_NAMES, acc_filter, gauge_strain, gauge_voltage, pot_angle, pot_voltage
from .servo import (
    ServoLinear,
    joint_additions,
    servo_derivatives,
    servo_law,
    servo_linear,
    servo_state_names,
    servo_vector,
)

__all__ = ["SENSOR_NAMES", "ServoLinear", "acc_filter", "gauge_strain",
           "gauge_voltage", "joint_additions", "lsb", "pot_angle", "pot_voltage", "quantize",
           "servo_derivatives", "servo_law", "servo_linear", "servo_state_names",
           "servo_vector"]
