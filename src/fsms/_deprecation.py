"""Deprecated names that keep working for one deprecation period (see CHANGELOG.md).

Every renamed public name warns with a :class:`DeprecationWarning` that says what to use
instead; the CHANGELOG's deprecation table lists each with the version it was renamed in
and the one it goes away in.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any

from .errors import InputError

__all__ = ["REMOVAL", "SINCE", "deprecated_alias", "no_other_kwargs", "renamed_band",
           "renamed_kwarg", "warn_renamed"]

#: the release the current renames landed in, and the one that removes the old names
SINCE = "0.2.0"
REMOVAL = "0.4.0"


def warn_renamed(old: str, new: str, stacklevel: int = 3) -> None:
    warnings.warn(f"{old} is deprecated since fsms {SINCE} (removed in {REMOVAL}); use "
                  f"{new}", DeprecationWarning, stacklevel=stacklevel)


def renamed_kwarg(kwargs: dict[str, Any], old: str, new: str, value: Any, owner: str,
                  default: Any = None, stacklevel: int = 4) -> Any:
    """``value`` of keyword ``new``, or the deprecated keyword ``old`` popped from
    ``kwargs`` (warns; both given is an error)."""
    if old not in kwargs:
        return value
    old_value = kwargs.pop(old)
    if old_value is None:  # "not given" (callers that forward optional arguments)
        return value
    if value is not default:
        raise InputError(f"{owner}: give {new}= only ({old}= is its deprecated name)")
    warn_renamed(f"{owner}({old}=...)", f"{new}=", stacklevel=stacklevel)  # at the caller
    return old_value


def deprecated_alias(func: Callable, old: str) -> Callable:
    """A function called ``old`` that warns and calls ``func``."""

    @functools.wraps(func)
    def alias(*args, **kwargs):
        warn_renamed(f"{func.__module__}.{old}", f"{func.__module__}.{func.__name__}")
        return func(*args, **kwargs)

    alias.__name__ = alias.__qualname__ = old
    alias.__doc__ = f"Deprecated name of :func:`{func.__name__}` (since {SINCE})."
    return alias


def no_other_kwargs(kwargs: dict[str, Any], owner: str) -> None:
    """A deprecated-keyword catch-all must be empty once the old names are taken."""
    if kwargs:
        raise TypeError(f"{owner}() got an unexpected keyword argument "
                        f"{next(iter(kwargs))!r}")


def renamed_band(kwargs: dict[str, Any], fmin_hz: Any, fmax_hz: Any, owner: str
                 ) -> tuple[Any, Any]:
    """``(fmin_hz, fmax_hz)``, taking the deprecated ``fmin=`` / ``fmax=`` (also Hz)."""
    fmin_hz = renamed_kwarg(kwargs, "fmin", "fmin_hz", fmin_hz, owner, stacklevel=5)
    fmax_hz = renamed_kwarg(kwargs, "fmax", "fmax_hz", fmax_hz, owner, stacklevel=5)
    no_other_kwargs(kwargs, owner)
    return fmin_hz, fmax_hz
