"""Deprecated: the linear models live in :mod:`fsms.lti` (since 0.2, removal in 0.4).

``fsms.linear`` was three concepts in one module (linearisation and modes, the plant,
transfer functions); they are :mod:`fsms.lti.linearization`, :mod:`fsms.lti.statespace` and
:mod:`fsms.lti.transfer`.  This shim keeps every public name importable from here (no
warning yet: the documentation still shows it; see the deprecation table in CHANGELOG.md).
"""

from .lti.linearization import (
    JOINT_CONDITIONS,
    LinearModel,
    Modes,
    linearize,
    modes,
    steady_state,
)
from .lti.statespace import PLANT_INPUTS, PLANT_OUTPUTS, output_rows, plant
from .lti.transfer import ZPK, transfer_function

__all__ = ["JOINT_CONDITIONS", "PLANT_INPUTS", "PLANT_OUTPUTS", "ZPK", "LinearModel", "Modes",
           "linearize", "modes", "output_rows", "plant", "steady_state", "transfer_function"]
