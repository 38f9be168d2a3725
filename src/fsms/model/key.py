"""The cache key of a derived model (a leaf: no SymPy, so a cached model loads without it).

The key names the structure and hashes what the derivation depends on: the schema number,
fsms's and SymPy's versions and the modelling source itself (``derive.py``, ``compile.py``).
"""

from __future__ import annotations

import hashlib
from importlib import metadata
from pathlib import Path

from .._version import __version__

__all__ = ["SCHEMA", "model_key"]

# Bump when the derivation changes, so cached models from older code are not reused.
SCHEMA = 6


def _source_digest() -> str:
    """Hash of the modelling code itself: editing it invalidates every cached model."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha1()
    for name in ("derive.py", "compile.py"):
        try:
            h.update((here / name).read_bytes())
        except OSError:
            h.update(name.encode())
    return h.hexdigest()[:10]


def _sympy_version() -> str:
    try:  # the installed distribution's version, without importing SymPy (~0.4 s)
        return metadata.version("sympy")
    except metadata.PackageNotFoundError:  # pragma: no cover - e.g. a vendored SymPy
        import sympy

        return str(sympy.__version__)


_DIGEST = _source_digest()
_KEYS: dict[tuple[str, int, int], str] = {}


def model_key(formulation: str, n_links: int, n_modes: int) -> str:
    """Cache key: structure, code version and the modelling source."""
    k = (formulation, int(n_links), int(n_modes))
    if k not in _KEYS:
        text = (f"{formulation}-{n_links}-{n_modes}-{SCHEMA}-{__version__}-"
                f"{_sympy_version()}-{_DIGEST}")
        digest = hashlib.sha1(text.encode()).hexdigest()[:12]
        _KEYS[k] = f"{formulation}-L{n_links}-N{n_modes}-{digest}"
    return _KEYS[k]
