"""Compiled code: the numba back end (optional, :mod:`.backend`), the one loader of
generated modules (:mod:`.modules`) and the compiled building blocks the kernels share."""

from .backend import available, njit
from .modules import load_generated

__all__ = ["available", "load_generated", "njit"]
