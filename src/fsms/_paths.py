"""Where fsms keeps what it derives and compiles (a leaf: standard library only)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir() -> Path:
    """Where derived and compiled models are kept (``FSMS_CACHE_DIR`` overrides)."""
    env = os.environ.get("FSMS_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fsms"
