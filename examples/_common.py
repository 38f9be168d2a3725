"""Shared by the examples: where to write outputs (argv[1], or a new temporary directory)."""

import sys
import tempfile
from pathlib import Path


def out_dir() -> Path:
    """The output directory: the first command-line argument, or a fresh temporary one."""
    d = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="fsms-ex-"))
    d.mkdir(parents=True, exist_ok=True)
    return d
