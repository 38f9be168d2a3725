"""TOML files a user gives fsms (rig, controller, DAQ configuration): the one reader.

Every problem is one line naming the file: not found, unreadable, a syntax error, or
nesting deep enough to exhaust the parser's recursion (hostile input).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .errors import InputError

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["parse_toml", "read_toml"]


def parse_toml(text: str, where: str, error: type[InputError] = InputError) -> dict[str, Any]:
    """The tables of ``text``; ``where`` starts every message (e.g. the file's name)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: TOML syntax error: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays/tables recursively
        raise error(f"{where}: TOML nested too deeply") from None


def read_toml(path: str | Path, label: str, error: type[InputError] = InputError
              ) -> dict[str, Any]:
    """The tables of the file at ``path``; ``label`` (e.g. ``--controller``) starts every
    message."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{label}: file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{label}: cannot read {p}: {exc}") from None
    return parse_toml(text, f"{label}: {p.name}", error)
