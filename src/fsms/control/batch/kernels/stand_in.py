"""Stand-ins for the per-structure names of the kernel templates, so that the templates are
importable (and lintable) modules.  A generated module defines these names for its model
structure instead (:func:`fsms.control.batch.kernels.instantiate`); the stand-ins' sizes are
those of the smallest structure (one coordinate of each kind, ``N = 2``), and the functions
only say that they are stand-ins.
"""

from __future__ import annotations

from ..linear import LANES, row_layout

__all__ = ["NM", "NR", "NW", "RAF", "RB", "RBF", "RE0", "RE1", "RF", "RFIT", "RFON", "RNE", "RNS",
           "ROK", "RPK", "RQ", "RT", "RTU", "RW1", "RX", "W_HV", "W_M", "W_QDS", "W_QS",
           "L", "N", "S", "mm_w", "step", "step_torque", "vt_w"]

N = 2  # coordinates: the joint and one mode
NM = N - 1
S = 2 * N

# nonlinear template: the model functions' work array (q, qd, mass matrix, velocity terms)
W_QS = 0
W_QDS = N
W_M = 2 * N
W_HV = W_M + N * N
NW = W_HV + N

# linear template: lanes and the rows of the block work array
L = LANES
_ROWS = row_layout(S)
NR = _ROWS["NR"]
RAF, RB, RBF, RF, RT, RX, RQ = (_ROWS[k] for k in ("RAF", "RB", "RBF", "RF", "RT", "RX", "RQ"))
RTU, RW1, ROK, RNE, RE0, RE1 = (_ROWS[k] for k in ("RTU", "RW1", "ROK", "RNE", "RE0", "RE1"))
RFIT, RFON, RNS, RPK = (_ROWS[k] for k in ("RFIT", "RFON", "RNS", "RPK"))


def _stand_in(*args):
    raise NotImplementedError("a kernel template's stand-in: use the generated module "
                              "(fsms.control.batch.nonlinear.kernel / .linear.kernel)")


mm_w = vt_w = step = step_torque = _stand_in
