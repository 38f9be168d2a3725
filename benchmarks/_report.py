"""Shared helper for the identification benchmarks: replace one section of a results file."""

from __future__ import annotations

import re
from pathlib import Path


def write_section(path: str | Path, name: str, text: str) -> None:
    """Put ``text`` between ``<!-- name -->`` markers in ``path`` (created if missing)."""
    path = Path(path)
    old = path.read_text() if path.exists() else "# Identification benchmarks\n\n"
    block = f"<!-- {name} -->\n{text.rstrip()}\n<!-- /{name} -->"
    pat = re.compile(rf"<!-- {re.escape(name)} -->.*?<!-- /{re.escape(name)} -->", re.S)
    new = pat.sub(lambda m: block, old) if pat.search(old) else old.rstrip() + "\n\n" + block
    path.write_text(new + "\n")
