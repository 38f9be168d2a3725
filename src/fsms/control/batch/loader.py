"""Interim loader of the generated batch kernels (until fsms.jit.modules lands here)."""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from types import ModuleType

_MODULES: dict[str, ModuleType] = {}


def load_generated(kind: str, source: str) -> ModuleType:
    from pathlib import Path

    here = Path(__file__).parent
    deps = sorted((here / "kernels").glob("*.py")) + [here.parent / "dls.py"]
    key = hashlib.sha1(source.encode() + b"".join(p.read_bytes() for p in deps)).hexdigest()[:16]
    mod = _MODULES.get(key)
    if mod is not None:
        return mod
    from ...model.jit import jit_dir

    name = f"fsms_{kind}_{key}"
    path = jit_dir() / f"{name}.py"
    if not path.exists():
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(source, encoding="utf-8")
        tmp.replace(path)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _MODULES[key] = mod
    return mod
