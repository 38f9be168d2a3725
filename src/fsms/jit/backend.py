"""numba when it is importable, plain Python otherwise.

Every compiled function of fsms is ordinary Python decorated with :func:`njit`.  With numba
in use (installed, importable and not switched off by ``FSMS_JIT=0``) the decorator is
``numba.njit`` with on-disk caching; without it the function is returned unchanged, so every
result is the same, only slower.  Generated modules are written and imported by
:mod:`fsms.jit.modules`.
"""

from __future__ import annotations

import os
from contextlib import contextmanager

__all__ = ["OPTIONS_TAG", "available", "backend", "caching_disabled", "njit", "numba_module",
           "numba_version"]


def _import_numba():
    if os.environ.get("FSMS_JIT", "1").strip().lower() in ("0", "off", "no", "false"):
        return None
    try:
        import numba  # optional dependency: imported here so fsms works without it
    except Exception:  # noqa: BLE001 - any failure to import means: no JIT
        return None
    return numba


_NUMBA = _import_numba()
# part of the hash of every generated module: a change of the compile options must not
# reuse machine code cached under the old ones
OPTIONS_TAG = "nogil fastmath=contract,arcp,nsz"
_NO_CACHE = [0]  # > 0 while a generated module is executed from memory (no file to cache by)


def available() -> bool:
    """True when the numba back end is in use."""
    return _NUMBA is not None


def numba_module():
    """The numba module in use, or None (not installed, broken, or ``FSMS_JIT=0``)."""
    return _NUMBA


def numba_version() -> str | None:
    return None if _NUMBA is None else str(_NUMBA.__version__)


def backend() -> str:
    """``'numba <version>'`` or ``'python'``."""
    return f"numba {_NUMBA.__version__}" if _NUMBA is not None else "python"


@contextmanager
def caching_disabled():
    """Functions decorated inside this block compile without numba's disk cache (used by
    :mod:`fsms.jit.modules` for a module that has no file, which numba cannot cache by)."""
    _NO_CACHE[0] += 1
    try:
        yield
    finally:
        _NO_CACHE[0] -= 1


def njit(fn=None, *, signature: str | None = None, cache: bool = True,
         inline: str = "never", error_model: str = "python"):
    """``numba.njit`` with on-disk caching when numba is available, else ``fn`` unchanged.

    Usable as ``@njit``, ``@njit(signature="f8(f8[::1])")`` or ``njit(fn)``.  An explicit
    signature compiles one version eagerly (at import, or loaded from the cache) and keeps
    callers from compiling new versions for constant arguments (numba types a constant
    argument of an inner call as a literal and would specialise on each value).  Caching
    needs ``fn`` to be defined in a real file.  ``error_model='numpy'``: a division by zero
    gives inf/nan instead of raising, so loops that should vectorise carry no zero tests.
    """
    def wrap(f):
        if _NUMBA is None:
            return f
        # FMA contraction and reciprocal division: faster kernels; no flag that lets LLVM
        # assume finite values (the integrators test for inf/nan)
        opts = {"cache": cache and _NO_CACHE[0] == 0, "nogil": True, "inline": inline,
                "fastmath": {"contract", "arcp", "nsz"}, "error_model": error_model}
        if signature is not None:
            return _NUMBA.njit(signature, **opts)(f)
        return _NUMBA.njit(**opts)(f)

    return wrap if fn is None else wrap(fn)
