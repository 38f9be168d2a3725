"""The linear kernel's lane blocks: how many systems side by side, and the rows of their
work array (shared by the template and the generator of its unrolled steps)."""

from __future__ import annotations

__all__ = ["LANES", "row_layout"]

#: systems per lane block: the kernel steps L systems side by side (SIMD across systems)
LANES = 16


def row_layout(S: int) -> dict[str, int]:
    """Row offsets of a lane block's work array for S states (``NR``: the row count).

    Rows ``0 .. S*S-1`` hold the closed-loop matrix ``Ad``, then ``RAF`` the torque-driven
    ``Af``, ``RB``/``RBF`` their input columns, ``RF`` the law's row, ``RT`` the torque's,
    ``RX`` the state, ``RQ`` locked mode 1, then scalars and accumulators (the zeta fit
    ``RFIT`` has five sums, ``RPK`` four peaks)."""
    rows = {}
    at = S * S
    for name, size in (("RAF", S * S), ("RB", S), ("RBF", S), ("RF", S), ("RT", S),
                       ("RX", S), ("RQ", S // 2 - 1), ("RTU", 1), ("RW1", 1), ("ROK", 1),
                       ("RNE", 1), ("RE0", 1), ("RE1", 1), ("RFIT", 5), ("RFON", 1),
                       ("RNS", 1), ("RPK", 4)):
        rows[name] = at
        at += size
    rows["NR"] = at
    return rows
