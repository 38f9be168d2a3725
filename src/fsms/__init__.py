"""fsms: flexible-structure-mounted manipulator systems.

Describe a rig (:func:`load_params`), build its model (:func:`build_model`), analyse its
linear modes (:func:`modes`), and simulate it (``fsms.simulate(model, duration, ...)``,
:mod:`fsms.simulate`).
"""

__version__ = "0.1.0"

from .linear import Modes, linearize, modes  # noqa: E402
from .model import NumericModel, build_model  # noqa: E402
from .params import Params, ParamsError, list_presets, load_params  # noqa: E402

_LAZY = {"simulate", "SimulationResult"}  # the simulation engine imports numba: on first use


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        _simulate = importlib.import_module(".simulate", __name__)
        return _simulate if name == "simulate" else getattr(_simulate, name)
    raise AttributeError(f"module 'fsms' has no attribute {name!r}")


__all__ = [
    "Modes",
    "NumericModel",
    "Params",
    "ParamsError",
    "SimulationResult",
    "__version__",
    "build_model",
    "linearize",
    "list_presets",
    "load_params",
    "modes",
    "simulate",
]
