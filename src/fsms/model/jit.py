"""JIT back end for the numeric model: numba when it is importable, plain Python otherwise.

The simulation kernels (right-hand side, Jacobian, integrator loops) are written once as
ordinary Python in :mod:`fsms.simulate._kernels`.  For each model structure that text is
appended to the model's generated source (:func:`fsms.model.compile.generate_source`) and
written as a real module file under ``cache_dir()/jit``, named by a hash of its content.
Importing that file and decorating its functions with ``numba.njit(cache=True)`` lets
numba keep the machine code next to it, so a second run of the same structure loads in a
fraction of a second instead of compiling again (see ``docs/bench-simulate.md``).

Without numba (not installed, broken, or ``FSMS_JIT=0``) the same module runs as Python:
every result is the same, only slower.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType

__all__ = ["available", "backend", "jit_dir", "load_module", "njit", "numba_module",
           "numba_version", "write_module"]


def _import_numba():
    if os.environ.get("FSMS_JIT", "1").strip().lower() in ("0", "off", "no", "false"):
        return None
    try:
        import numba
    except Exception:  # noqa: BLE001 - any failure to import means: no JIT
        return None
    return numba


_NUMBA = _import_numba()
_OPTIONS_TAG = "nogil fastmath=contract,arcp,nsz"  # part of the kernel file names: a change
# of the compile options must not reuse machine code cached under the old ones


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
        if _NUMBA is None:
            return f
        # FMA contraction and reciprocal division: ~20 % faster kernels; no flag that lets
        # LLVM assume finite values (the integrators test for inf/nan)
        opts = {"cache": cache, "nogil": True, "inline": inline,
                "fastmath": {"contract", "arcp", "nsz"}}
        if signature is not None:
            return _NUMBA.njit(signature, **opts)(f)
        return _NUMBA.njit(**opts)(f)

    return wrap if fn is None else wrap(fn)


def jit_dir() -> Path:
    """Directory for generated kernel modules (``cache_dir()/jit``, or a temp dir)."""
    from .derive import cache_dir

    path = cache_dir() / "jit"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe{os.getpid()}"
        probe.write_text("")
        probe.unlink()
        return path
    except OSError:
        uid = os.getuid() if hasattr(os, "getuid") else 0
        tmp = Path(tempfile.gettempdir()) / f"fsms-jit-{uid}"
        tmp.mkdir(parents=True, exist_ok=True)
        return tmp


def write_module(stem: str, source: str) -> Path:
    """Write ``source`` as ``<jit_dir>/<stem>_<hash>.py`` unless that file already exists.

    The name carries a hash of the content (and of the back end), so an existing file is
    never rewritten: rewriting would change its time stamp and invalidate numba's cache.
    """
    digest = hashlib.sha1((source + backend() + _OPTIONS_TAG).encode()).hexdigest()[:12]
    path = jit_dir() / f"{stem}_{digest}.py"
    if not path.exists():
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(source, encoding="utf-8")
        os.replace(tmp, path)  # atomic; a concurrent writer produces the same bytes
    return path


def load_module(path: Path) -> ModuleType:
    """Import a module from a file path (once per process)."""
    name = "_fsms_jit_" + path.stem.replace("-", "_").replace(".", "_")
    mod = sys.modules.get(name)
    if mod is not None:
        return mod
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:  # pragma: no cover - only on a broken path
        raise ImportError(f"cannot load generated module {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return mod
