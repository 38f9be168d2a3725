"""Sensor models: potentiometer, accelerometer chain, strain-gauge bridge, ADC.

Kept as the public place these names always had; the equations live in
:mod:`fsms.rig.sensors` and :mod:`fsms.rig.adc`, their one home.
"""

from .rig.adc import adc
from .rig.sensors import SENSOR_NAMES, acc_filter

__all__ = ["SENSOR_NAMES", "acc_filter", "adc"]
