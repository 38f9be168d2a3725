"""numba when it is importable, plain Python otherwise.

Every compiled function of fsms is ordinary Python decorated with :func:`njit`.  With numba
in use (installed, importable and not switched off by ``FSMS_JIT=0``) the decorator is
``numba.njit`` with on-disk caching; without it the function is returned unchanged, so every
result is the same, only slower.  Generated modules are written and imported by
:mod:`fsms.jit.modules`.
"""

from __future__ import annotations

import os

__all__ = ["OPTIONS_TAG", "available", "backend", "njit", "numba_module", "numba_version",
           "without_file"]


def _import_numba():
    if os.environ.get("FSMS_JIT", "1").strip().lower() in ("0", "off", "no", "false"):
        return None
    try:
        import numba  # optional dependency: imported here so fsms works without it
    except Exception:  # noqa: BLE001 - any failure to import means: no JIT
        return None
    return numba


_STATE: list = []  # [numba module or None], filled on first use: importing numba takes
# a good fraction of a second, which commands that compile nothing need not pay


def _numba():
    if not _STATE:
        _STATE.append(_import_numba())
    return _STATE[0]
# part of the hash of every generated module: a change of the compile options must not
# reuse machine code cached under the old ones
OPTIONS_TAG = "nogil fastmath=contract,arcp,nsz"
_NO_FILE: set[str] = set()  # modules executed from memory: numba has no file to cache by


def available() -> bool:
    """True when the numba back end is in use."""
    return _numba() is not None


def numba_module():
    """The numba module in use, or None (not installed, broken, or ``FSMS_JIT=0``)."""
    return _numba()


def numba_version() -> str | None:
    nb = _numba()
    return None if nb is None else str(nb.__version__)


def backend() -> str:
    """``'numba <version>'`` or ``'python'``."""
    nb = _numba()
    return f"numba {nb.__version__}" if nb is not None else "python"


def without_file(module_name: str) -> None:
    """Functions of module ``module_name`` compile without numba's disk cache (used by
    :mod:`fsms.jit.modules` for a module it executes from memory, which has no file)."""
    _NO_FILE.add(module_name)


def njit(fn=None, *, signature: str | None = None, cache: bool = True,
         inline: str = "never"):
    """``numba.njit`` with on-disk caching when numba is available, else ``fn`` unchanged.

    Usable as ``@njit``, ``@njit(signature="f8(f8[::1])")`` or ``njit(fn)``.  An explicit
    signature compiles one version eagerly (at import, or loaded from the cache) and keeps
    callers from compiling new versions for constant arguments (numba types a constant
    argument of an inner call as a literal and would specialise on each value).  Caching
    needs ``fn`` to be defined in a real file.
    """
    def wrap(f):
        nb = _numba()
        if nb is None:
            return f
        # FMA contraction and reciprocal division: faster kernels; no flag that lets LLVM
        # assume finite values (the integrators test for inf/nan)
        opts = {"cache": cache and f.__module__ not in _NO_FILE, "nogil": True, "inline": inline,
                "fastmath": {"contract", "arcp", "nsz"}}
        if signature is not None:
            return nb.njit(signature, **opts)(f)
        return nb.njit(**opts)(f)

    return wrap if fn is None else wrap(fn)
