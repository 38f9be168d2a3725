"""Symbolic modelling (SymPy) and its compilation to fast numeric code.

The names are loaded on first use (PEP 562): a model loaded from the cache needs no SymPy.
"""

from importlib import import_module

__all__ = ["BeamConstants", "NumericModel", "SymbolicModel", "beam_constants", "build_model",
           "derive", "shapes"]

_WHERE = {"BeamConstants": "basis", "beam_constants": "basis", "shapes": "basis",
          "NumericModel": "compile", "build_model": "compile", "SymbolicModel": "derive",
          "derive": "derive"}


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(import_module(f"{__name__}.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
