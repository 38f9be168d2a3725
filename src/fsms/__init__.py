"""fsms: flexible-structure-mounted manipulator systems.

Describe a rig (:func:`load_params`), build its model (:func:`build_model`), and analyse its
linear modes (:func:`modes`).
"""

__version__ = "0.1.0"

from .linear import Modes, linearize, modes  # noqa: E402
from .model import NumericModel, build_model  # noqa: E402
from .params import Params, ParamsError, list_presets, load_params  # noqa: E402

__all__ = [
    "Modes",
    "NumericModel",
    "Params",
    "ParamsError",
    "__version__",
    "build_model",
    "linearize",
    "list_presets",
    "load_params",
    "modes",
]
