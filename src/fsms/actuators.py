"""The servo on the first micro joint (DC motor, gearbox, amplifier).

Kept as the public place these names always had; the equations live in
:mod:`fsms.rig.servo`, their one home.
"""

from .rig.servo import (
    ServoLinear,
    joint_additions,
    servo_derivatives,
    servo_linear,
    servo_state_names,
)

__all__ = ["ServoLinear", "joint_additions", "servo_derivatives", "servo_linear",
           "servo_state_names"]
