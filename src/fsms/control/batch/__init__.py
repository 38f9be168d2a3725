"""Batch closed-loop simulation of the coupling law over gains x plant draws (``fsms tune``).

:func:`batch_systems` packs the plant draws, :func:`simulate_batch` runs them with one of
the :data:`ENGINES` and returns summary numbers (:data:`METRICS`) per system.  The engines
(:mod:`.nonlinear`, :mod:`.linear`) compile kernels made from the templates in
:mod:`.kernels` for each model structure.
"""

from .engine import ENGINES, FIT_FLOOR, METRICS, BatchResult, simulate_batch
from .systems import LIMITS, BatchSystems, batch_limits, batch_systems, perturbed

__all__ = ["ENGINES", "FIT_FLOOR", "LIMITS", "METRICS", "BatchResult", "BatchSystems",
           "batch_limits", "batch_systems", "perturbed", "simulate_batch"]
