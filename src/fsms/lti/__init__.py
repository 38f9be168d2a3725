"""Linear time-invariant models of a rig.

- :mod:`~fsms.lti.linearization`: linearisation at rest or about a steady spin, linear modes;
- :mod:`~fsms.lti.statespace`: servo + mechanism + sensors as a python-control ``StateSpace``;
- :mod:`~fsms.lti.transfer`: transfer functions (:class:`ZPK`) with the sensor delay;
- :mod:`~fsms.lti.zoh`: zero-order-hold discretisation;
- :mod:`~fsms.lti.symbolic`: the paper's symbolic transfer functions (eqs. 11-14; SymPy).
"""

from .linearization import JOINT_CONDITIONS, LinearModel, Modes, linearize, modes, steady_state
from .statespace import PLANT_INPUTS, PLANT_OUTPUTS, plant
from .transfer import ZPK, transfer_function
from .zoh import zoh

__all__ = ["JOINT_CONDITIONS", "PLANT_INPUTS", "PLANT_OUTPUTS", "ZPK", "LinearModel", "Modes",
           "linearize", "modes", "plant", "steady_state", "transfer_function", "zoh"]
