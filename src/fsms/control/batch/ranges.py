"""Systems of a batch cut into ranges, run on a few threads (a leaf of the batch engines:
the linear and nonlinear engines take one, :mod:`.engine` makes it)."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

__all__ = ["Ranges"]


@dataclass(frozen=True)
class Ranges:
    """Systems ``0..n-1`` cut into contiguous ranges (starts on multiples of ``align``),
    a few per thread so that systems stopped early (diverged) do not idle a thread."""

    n: int
    threads: int = 1
    align: int = 1

    def bounds(self) -> list[tuple[int, int]]:
        blocks = -(-self.n // self.align)
        pieces = max(1, min(blocks, 4 * self.threads if self.threads > 1 else 1))
        cuts = [self.align * (blocks * k // pieces) for k in range(pieces)] + [self.n]
        return [(a, min(b, self.n)) for a, b in zip(cuts[:-1], cuts[1:]) if a < b]

    def run(self, fn: Callable[[int, int], None]) -> None:
        """``fn(a, b)`` for every range, on ``threads`` threads."""
        bounds = self.bounds()
        if self.threads <= 1 or len(bounds) <= 1:
            for a, b in bounds:
                fn(a, b)
            return
        with ThreadPoolExecutor(min(self.threads, len(bounds))) as pool:
            for f in [pool.submit(fn, a, b) for a, b in bounds]:
                f.result()
