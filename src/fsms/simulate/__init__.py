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
from importlib import import_module as _import_module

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

# Names are imported from their submodule on first use (PEP 562): the sampled plant, the
# real-time loop and `fsms control` do not load the integrators of the engine, whose
# compiled kernels take about half a second to load from numba's cache.
_WHERE = {
    **dict.fromkeys(("JOINT_CONDITIONS", "METHODS", "AccelerationLaw", "MotionFunction",
                     "rhs_function", "simulate"), "engine"),
    "VirtualPlant": "plant",
    "SimulationResult": "result",
    **dict.fromkeys(("Excitation", "LinearLaw", "run_sampled"), "sampled"),
    **dict.fromkeys(("BaseMotion", "modal_damping", "spin_up", "tip_deflection",
                     "tip_impulse"), "scenarios"),
    **dict.fromkeys(("Signal", "constant", "random_signal", "rest_to_rest", "sweep",
                     "table"), "signals"),
}


class _CallablePackage(_types.ModuleType):
    """Lets ``fsms.simulate(...)`` call :func:`simulate` while ``fsms.simulate.X`` stays the
    package (a function of the same name would hide the package from ``import ... as``)."""

    def __call__(self, *args, **kwargs):
        return _import_module(".engine", __name__).simulate(*args, **kwargs)


def __getattr__(name: str):
    if name == "JOINT_MODES":  # deprecated name of JOINT_CONDITIONS
        return _import_module(".engine", __name__).JOINT_MODES  # the warning is the engine's
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(_import_module("." + where, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


_sys.modules[__name__].__class__ = _CallablePackage
