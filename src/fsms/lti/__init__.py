"""Linear time-invariant models: discretisation (more of fsms.linear moves here)."""

from .zoh import zoh

__all__ = ["zoh"]
