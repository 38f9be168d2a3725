"""fsms: flexible-structure-mounted manipulator systems.

Describe a rig (:func:`load_params`), build its model (:func:`build_model`), analyse its
linear modes (:func:`modes`), and simulate it (``fsms.simulate(model, duration, ...)``,
:mod:`fsms.simulate`).

``import fsms`` is light (no SymPy, SciPy, numba, matplotlib, h5py or python-control): the
names that need them are imported on first use (PEP 562), so ``fsms --help`` and
``fsms params`` start fast.
"""

from __future__ import annotations

import importlib
import importlib.util

from ._version import __version__
from .params import Params, ParamsError, list_presets, load_params

# name -> module that owns it, imported on first access
_LAZY = {
    "Modes": "lti", "linearize": "lti", "modes": "lti",
    "NumericModel": "model", "build_model": "model",
    "SimulationResult": "simulate",
    "simulate": "simulate",  # the package itself (callable: fsms.simulate(model, ...))
}


def __getattr__(name: str):
    owner = _LAZY.get(name)
    if owner is None:
        # a subpackage used as an attribute after `import fsms` (fsms.linear.plant, ...):
        # imported eagerly before, so code written then keeps working
        if name.startswith("_") or importlib.util.find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module 'fsms' has no attribute {name!r}")
        owner = name
    module = importlib.import_module(f".{owner}", __name__)
    value = module if name == owner else getattr(module, name)
    globals()[name] = value  # once: later accesses are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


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
