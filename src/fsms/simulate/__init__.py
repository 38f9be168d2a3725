"""Nonlinear simulation of FSMS models: compiled right-hand side, integrators, inputs.

- :func:`simulate` integrates a :class:`~fsms.NumericModel` and returns a
  :class:`SimulationResult` (every signal, energy, coupling momentum; CSV/HDF5; plots).
- Inputs: :class:`Signal` (:func:`constant`, :func:`table`, :func:`rest_to_rest`,
  :func:`sweep`, :func:`random_signal`), :class:`BaseMotion` (:func:`spin_up`),
  :class:`AccelerationLaw`,
  :class:`MotionFunction`.
- Scenarios: :func:`tip_impulse`, :func:`tip_deflection`, :func:`modal_damping`.
- :func:`rhs_function`: the compiled ``f(t, x)`` for use with any integrator.
- :func:`run_sampled`: the servo-driven rig (:class:`VirtualPlant`) sampled with a
  controller in the loop (:class:`LinearLaw` compiled, or any controller), an
  :class:`Excitation` (excitation, centering, taps), ADC/DAC.

The package itself is callable: ``fsms.simulate(model, 10.0, ...)`` is
``fsms.simulate.simulate(model, 10.0, ...)``.
"""

import sys as _sys
import types as _types

from . import engine as _engine
from .engine import (
    JOINT_CONDITIONS,
    METHODS,
    AccelerationLaw,
    MotionFunction,
    rhs_function,
    simulate,
)
from .plant import VirtualPlant
from .result import SimulationResult
from .sampled import Excitation, LinearLaw, run_sampled
from .scenarios import BaseMotion, modal_damping, spin_up, tip_deflection, tip_impulse
from .signals import Signal, constant, random_signal, rest_to_rest, sweep, table

__all__ = [
    "JOINT_CONDITIONS",
    "METHODS",
    "AccelerationLaw",
    "BaseMotion",
    "Excitation",
    "LinearLaw",
    "MotionFunction",
    "Signal",
    "SimulationResult",
    "VirtualPlant",
    "constant",
    "modal_damping",
    "random_signal",
    "rest_to_rest",
    "rhs_function",
    "run_sampled",
    "simulate",
    "spin_up",
    "sweep",
    "table",
    "tip_deflection",
    "tip_impulse",
]


class _CallablePackage(_types.ModuleType):
    """Lets ``fsms.simulate(...)`` call :func:`simulate` while ``fsms.simulate.X`` stays the
    package (a function of the same name would hide the package from ``import ... as``)."""

    def __call__(self, *args, **kwargs):
        return simulate(*args, **kwargs)


def __getattr__(name: str):
    if name == "JOINT_MODES":  # deprecated name of JOINT_CONDITIONS
        return _engine.JOINT_MODES  # the warning is the engine's
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_sys.modules[__name__].__class__ = _CallablePackage
