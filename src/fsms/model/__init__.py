"""Symbolic modelling (SymPy) and its compilation to fast numeric code."""

from .basis import BeamConstants, beam_constants, shapes
from .compile import NumericModel, build_model
from .derive import SymbolicModel, derive

__all__ = ["BeamConstants", "NumericModel", "SymbolicModel", "beam_constants", "build_model",
           "derive", "shapes"]
