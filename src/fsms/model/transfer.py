"""Deprecated: moved to :mod:`fsms.lti.symbolic` (since 0.2, removal in 0.4).

The symbolic transfer functions are built on the linear model (:mod:`fsms.lti`), which is
downstream of :mod:`fsms.model`; this shim keeps the old import path working.
"""

from ..lti.symbolic import SYM, ServoTransfer, numeric_symbols, s, servo_transfer

__all__ = ["SYM", "ServoTransfer", "numeric_symbols", "s", "servo_transfer"]
